//! The mapper's stages as a spinner on stderr and their wall times.

use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

use super::{Progress, StageTime};

pub(super) struct Stages {
    bar: ProgressBar,
    pub started: Instant,
    stage_started: Instant,
    current: &'static str,
    pub times: Vec<StageTime>,
}

impl Stages {
    pub fn new(progress: Progress) -> Self {
        let bar = match progress {
            Progress::Hidden => ProgressBar::hidden(),
            Progress::Stderr => {
                let bar = ProgressBar::new_spinner();
                if let Ok(style) = ProgressStyle::with_template("{spinner} sfm: {msg} ({elapsed})")
                {
                    bar.set_style(style);
                }
                bar.enable_steady_tick(std::time::Duration::from_millis(200));
                bar
            }
        };
        let now = Instant::now();
        Stages {
            bar,
            started: now,
            stage_started: now,
            current: "",
            times: Vec::new(),
        }
    }

    pub fn start(&mut self, stage: &'static str) {
        self.finish_stage();
        self.current = stage;
        self.stage_started = Instant::now();
        self.bar.set_message(stage);
    }

    /// Adds the current stage's time to its entry (a stage of a rerun adds to the first's).
    pub fn finish_stage(&mut self) {
        if self.current.is_empty() {
            return;
        }
        let seconds = self.stage_started.elapsed().as_secs_f64();
        match self.times.iter_mut().find(|t| t.stage == self.current) {
            Some(time) => time.seconds += seconds,
            None => self.times.push(StageTime {
                stage: self.current,
                seconds,
            }),
        }
        self.current = "";
    }
}

impl Drop for Stages {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}
