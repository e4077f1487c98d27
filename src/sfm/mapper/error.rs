//! [`SfmError`]: why the mapper stopped without a model.

use crate::bridge::solver::SolverError;
use crate::sfm::rotation_averaging::RotationAveragingError;
use crate::sfm::tracks::TrackStats;
use crate::sfm::view_graph::ViewGraphError;

/// Why the mapper stopped without a model.
#[derive(Debug, thiserror::Error)]
pub enum SfmError {
    #[error(transparent)]
    Input(#[from] ViewGraphError),
    #[error(
        "{database}: the view graph is empty: {loaded} image pairs loaded, none kept ({reasons})"
    )]
    EmptyViewGraph {
        database: String,
        loaded: usize,
        reasons: String,
    },
    #[error("{database}: rotation averaging: {source}")]
    RotationAveraging {
        database: String,
        source: RotationAveragingError,
    },
    #[error(
        "{database}: no track spans {min_views} or more registered images: of {} candidate \
         tracks {} are shorter, {} longer than the maximum and {} inconsistent (the matched \
         pairs share too few features, as in a short chain of frames)",
        stats.candidate_tracks,
        stats.too_short,
        stats.too_long,
        stats.inconsistent
    )]
    NoTracks {
        database: String,
        min_views: usize,
        stats: TrackStats,
    },
    #[error("{database}: {stage}: {source}")]
    Solver {
        database: String,
        stage: &'static str,
        source: SolverError,
    },
    #[error("{database}: {stage}: {what}")]
    Degenerate {
        database: String,
        stage: &'static str,
        what: String,
    },
}
