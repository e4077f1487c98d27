//! Which image pairs to match: every pair, neighbours in name order, or neighbours by a global
//! descriptor (retrieval), so that the pairs grow linearly with the images.
//!
//! The global descriptor is VLAD (Jégou et al., CVPR 2010) of the images' own XFeat descriptors
//! over a small codebook learned from the capture by k-means. GloSplat-F retrieves with MegaLoc,
//! which is not available here; VLAD needs no second network and is what the help text names.

use std::collections::BTreeSet;

use rand::seq::SliceRandom as _;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::xfeat::{XFeatFeatures, DESCRIPTOR_DIM};

/// How pairs are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum PairMode {
    /// Every pair: n(n−1)/2, best for up to a few hundred photos.
    Exhaustive,
    /// Each photo with the next `overlap` photos in name order, numbered names in the order of
    /// their numbers (video frames).
    Sequential,
    /// Each photo with its `k` nearest photos by a global descriptor (VLAD of XFeat
    /// descriptors), plus the sequential neighbours when the names are numbered in order.
    Retrieval,
}

/// Options of the pair selection.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PairOptions {
    pub mode: PairMode,
    /// Retrieval: neighbours per photo (GloSplat-F's k = 20, SPEC §8).
    pub k: usize,
    /// Sequential: following photos per photo (COLMAP's `SequentialMatching.overlap` is 10);
    /// retrieval adds this many too where the names are numbered (0: none).
    pub overlap: usize,
    /// VLAD codebook size (Jégou et al. use 16–256; 32 keeps the descriptor at 2,048 values
    /// for XFeat's 64-d descriptors, 4,096 for SIFT's 128).
    pub vlad_words: usize,
    /// Seed of the k-means initialisation.
    pub seed: u64,
}

impl Default for PairOptions {
    fn default() -> Self {
        Self {
            mode: PairMode::Retrieval,
            k: 20,
            overlap: 10,
            vlad_words: 32,
            seed: 0,
        }
    }
}

/// Pairs (i, j) with i < j of `names.len()` images (indices into `names`), sorted. `global`
/// gives each image's unit global descriptor ([`Codebook::vlad`]); it is called only for
/// retrieval among more than `k` + 1 images, where the nearest are not simply all.
pub fn select_pairs<E>(
    names: &[String],
    options: &PairOptions,
    global: impl FnOnce() -> Result<Vec<Vec<f32>>, E>,
) -> Result<Vec<(usize, usize)>, E> {
    let n = names.len();
    // Numbered names in the order of their numbers (f2 before f10), else in name order.
    let order = capture_order(names);
    let in_name_order: Vec<usize> = (0..n).collect();
    let mut pairs = BTreeSet::new();
    match options.mode {
        PairMode::Exhaustive => add_all(n, &mut pairs),
        PairMode::Sequential => {
            let order = order.as_deref().unwrap_or(&in_name_order);
            add_sequential(order, options.overlap, &mut pairs);
        }
        PairMode::Retrieval => {
            if options.k + 1 >= n {
                add_all(n, &mut pairs);
            } else {
                add_nearest(&global()?, options.k, &mut pairs);
                if let Some(order) = &order {
                    add_sequential(order, options.overlap, &mut pairs);
                }
            }
        }
    }
    Ok(pairs.into_iter().collect())
}

/// Path F's global descriptors: VLAD of each image's XFeat descriptors.
pub fn xfeat_vlad(features: &[XFeatFeatures], options: &PairOptions) -> Vec<Vec<f32>> {
    let images: Vec<&[f32]> = features.iter().map(|f| f.descriptors.as_slice()).collect();
    let sample = codebook_sample(&images, DESCRIPTOR_DIM, options.vlad_words);
    let codebook = Codebook::learn(&sample, DESCRIPTOR_DIM, options.vlad_words, options.seed);
    images.iter().map(|d| codebook.vlad(d)).collect()
}

fn add_all(n: usize, pairs: &mut BTreeSet<(usize, usize)>) {
    for i in 0..n {
        for j in i + 1..n {
            pairs.insert((i, j));
        }
    }
}

/// Each image with the `overlap` images after it in `order` (indices into the names).
fn add_sequential(order: &[usize], overlap: usize, pairs: &mut BTreeSet<(usize, usize)>) {
    for (p, &i) in order.iter().enumerate() {
        for &j in order.iter().skip(p + 1).take(overlap) {
            pairs.insert((i.min(j), i.max(j)));
        }
    }
}

/// Each image with its `k` most similar others (cosine of the global descriptors); a pair found
/// from either side is kept once. An image whose descriptor is zero (it had no features)
/// retrieves none and is retrieved by none.
fn add_nearest(global: &[Vec<f32>], k: usize, pairs: &mut BTreeSet<(usize, usize)>) {
    let n = global.len();
    let empty: Vec<bool> = global.iter().map(|g| g.iter().all(|&x| x == 0.0)).collect();
    for i in (0..n).filter(|&i| !empty[i]) {
        let mut sims: Vec<(f32, usize)> = (0..n)
            .filter(|&j| j != i && !empty[j])
            .map(|j| (dot(&global[i], &global[j]), j))
            .collect();
        sims.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        for &(_, j) in sims.iter().take(k) {
            pairs.insert((i.min(j), i.max(j)));
        }
    }
}

/// When every name is one shared prefix, a number, and a shared suffix (`IMG_0012.jpg`,
/// `frame_12.png`): the indices in the order of the numbers, a capture order worth adding
/// sequential pairs for.
pub fn capture_order(names: &[String]) -> Option<Vec<usize>> {
    let split = |name: &str| -> Option<(String, String, u128)> {
        let stem_end = name.rfind('.').unwrap_or(name.len());
        let stem = &name[..stem_end];
        let digits_start = stem.trim_end_matches(|c: char| c.is_ascii_digit()).len();
        let number = stem[digits_start..].parse().ok()?;
        let (prefix, suffix) = (&stem[..digits_start], &name[stem_end..]);
        Some((prefix.to_string(), suffix.to_string(), number))
    };
    let keys: Vec<_> = names.iter().map(|n| split(n)).collect::<Option<_>>()?;
    let first = keys.first()?;
    if !keys.iter().all(|k| (&k.0, &k.1) == (&first.0, &first.1)) {
        return None;
    }
    let mut order: Vec<usize> = (0..names.len()).collect();
    order.sort_by(|&a, &b| keys[a].2.cmp(&keys[b].2).then(names[a].cmp(&names[b])));
    Some(order)
}

/// Whether the names are numbered ([`capture_order`]).
pub fn names_are_numbered(names: &[String]) -> bool {
    capture_order(names).is_some()
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Descriptors the codebook is learned from: about 500 per word in all (plenty for a codebook
/// this size, and a bound on its cost), spread evenly over the images and within each image, so
/// that every image speaks and one can be read at a time (`images`: each image's rows of `dim`).
pub fn codebook_sample(images: &[&[f32]], dim: usize, words: usize) -> Vec<f32> {
    let per_image = sample_per_image(images.len(), words);
    let mut sample = Vec::new();
    for local in images {
        sample.extend(sample_rows(local, dim, per_image));
    }
    sample
}

/// Rows per image for the codebook's sample ([`codebook_sample`]) of `images` images.
pub fn sample_per_image(images: usize, words: usize) -> usize {
    (500 * words).div_ceil(images.max(1)).max(1)
}

/// Up to `count` of `local`'s rows (of `dim` values), evenly spaced, concatenated.
pub fn sample_rows(local: &[f32], dim: usize, count: usize) -> Vec<f32> {
    let rows = local.len() / dim;
    let step = rows.div_ceil(count.max(1)).max(1);
    (0..rows)
        .step_by(step)
        .flat_map(|r| local[r * dim..(r + 1) * dim].iter().copied())
        .collect()
}

/// A VLAD codebook: `words` k-means centres of local descriptors of `dim` values.
pub struct Codebook {
    dim: usize,
    centres: Vec<Vec<f32>>,
}

impl Codebook {
    /// k-means (15 Lloyd iterations) of `sample`'s rows, started from `words` rows drawn with
    /// `seed`; one zero centre when the sample is empty.
    pub fn learn(sample: &[f32], dim: usize, words: usize, seed: u64) -> Self {
        let rows: Vec<&[f32]> = sample.chunks_exact(dim).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut centres: Vec<Vec<f32>> = rows
            .choose_multiple(&mut rng, words.max(1))
            .map(|r| r.to_vec())
            .collect();
        if centres.is_empty() {
            centres.push(vec![0.0; dim]);
        }
        let mut codebook = Self { dim, centres };
        for _ in 0..15 {
            let mut sums = vec![vec![0f32; dim]; codebook.centres.len()];
            let mut counts = vec![0usize; codebook.centres.len()];
            for d in &rows {
                let w = codebook.nearest_word(d);
                counts[w] += 1;
                sums[w].iter_mut().zip(*d).for_each(|(s, x)| *s += x);
            }
            for (c, (s, &n)) in codebook.centres.iter_mut().zip(sums.iter().zip(&counts)) {
                if n > 0 {
                    c.iter_mut().zip(s).for_each(|(c, s)| *c = s / n as f32);
                }
            }
        }
        codebook
    }

    fn nearest_word(&self, d: &[f32]) -> usize {
        let mut best = (f32::INFINITY, 0);
        for (w, c) in self.centres.iter().enumerate() {
            let dist: f32 = c.iter().zip(d).map(|(a, b)| (a - b) * (a - b)).sum();
            if dist < best.0 {
                best = (dist, w);
            }
        }
        best.1
    }

    /// VLAD of one image's rows: residuals to the nearest word summed per word, signed square
    /// root, each word's block L2-normalized (intra-normalization, Arandjelović & Zisserman
    /// 2013), then the whole.
    pub fn vlad(&self, local: &[f32]) -> Vec<f32> {
        let dim = self.dim;
        let mut v = vec![0f32; self.centres.len() * dim];
        for d in local.chunks_exact(dim) {
            let w = self.nearest_word(d);
            let block = &mut v[w * dim..(w + 1) * dim];
            for ((b, x), c) in block.iter_mut().zip(d).zip(&self.centres[w]) {
                *b += x - c;
            }
        }
        for x in v.iter_mut() {
            *x = x.signum() * x.abs().sqrt();
        }
        for block in v.chunks_mut(dim) {
            normalize(block);
        }
        normalize(&mut v);
        v
    }
}

pub fn normalize(v: &mut [f32]) {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if n > 0.0 {
        v.iter_mut().for_each(|x| *x /= n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("IMG_{i:04}.jpg")).collect()
    }

    /// Images whose descriptors are one of three "places": noisy copies of a place's own set.
    fn three_places(per_place: usize) -> Vec<XFeatFeatures> {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        use rand::Rng;
        let places: Vec<Vec<f32>> = (0..3)
            .map(|_| {
                (0..200 * DESCRIPTOR_DIM)
                    .map(|_| rng.gen_range(-1.0..1.0))
                    .collect()
            })
            .collect();
        (0..3 * per_place)
            .map(|i| {
                let place = &places[i % 3];
                let mut descriptors = Vec::new();
                for r in 0..200 {
                    let mut d: Vec<f32> = (0..DESCRIPTOR_DIM)
                        .map(|k| place[r * DESCRIPTOR_DIM + k] + rng.gen_range(-0.2..0.2))
                        .collect();
                    normalize(&mut d);
                    descriptors.extend(d);
                }
                XFeatFeatures {
                    keypoints: vec![[0.0, 0.0]; 200],
                    scores: vec![1.0; 200],
                    descriptors,
                    image_size: (64, 64),
                }
            })
            .collect()
    }

    #[test]
    fn exhaustive_and_sequential_counts() {
        let mut o = PairOptions {
            mode: PairMode::Exhaustive,
            ..Default::default()
        };
        let no_global = || -> Result<Vec<Vec<f32>>, ()> { panic!("not retrieval") };
        assert_eq!(select_pairs(&names(6), &o, no_global).unwrap().len(), 15);
        o.mode = PairMode::Sequential;
        o.overlap = 2;
        assert_eq!(
            select_pairs(&names(6), &o, no_global).unwrap(),
            vec![
                (0, 1),
                (0, 2),
                (1, 2),
                (1, 3),
                (2, 3),
                (2, 4),
                (3, 4),
                (3, 5),
                (4, 5)
            ]
        );
    }

    #[test]
    fn retrieval_pairs_images_of_the_same_place_and_grows_linearly() {
        let f = three_places(8); // 24 images, place = index mod 3
        let unordered: Vec<String> = (0..24)
            .map(|i| format!("photo-{}.jpg", (b'a' + i as u8) as char))
            .collect();
        let o = PairOptions {
            k: 5,
            ..Default::default()
        };
        let pairs = select_pairs(&unordered, &o, || Ok::<_, ()>(xfeat_vlad(&f, &o))).unwrap();
        assert!(pairs.len() <= 24 * 5 && pairs.len() >= 24 * 5 / 2);
        let same = pairs.iter().filter(|(i, j)| i % 3 == j % 3).count();
        assert_eq!(same, pairs.len(), "every retrieved pair shows one place");
    }

    #[test]
    fn sequential_pairs_follow_the_numbers_not_the_spelling() {
        // Sorted as text: f1, f10, f11, f2, …; captured f1, f2, …, f11.
        let mut names: Vec<String> = (1..=11).map(|i| format!("f{i}.jpg")).collect();
        names.sort();
        let o = PairOptions {
            mode: PairMode::Sequential,
            overlap: 1,
            ..Default::default()
        };
        let no_global = || -> Result<Vec<Vec<f32>>, ()> { panic!("not retrieval") };
        let pairs = select_pairs(&names, &o, no_global).unwrap();
        let named: Vec<(&str, &str)> = pairs
            .iter()
            .map(|&(i, j)| (names[i].as_str(), names[j].as_str()))
            .collect();
        assert_eq!(pairs.len(), 10);
        assert!(named.contains(&("f10.jpg", "f9.jpg")) && named.contains(&("f10.jpg", "f11.jpg")));
        assert!(!named.contains(&("f1.jpg", "f10.jpg")));
    }

    #[test]
    fn an_image_without_features_is_not_retrieved() {
        let names: Vec<String> = (0..5)
            .map(|i| format!("p{}.jpg", (b'a' + i) as char))
            .collect();
        let mut global = vec![
            vec![1.0, 0.0],
            vec![0.9, 0.1],
            vec![0.0, 1.0],
            vec![0.1, 0.9],
        ];
        global.insert(2, vec![0.0, 0.0]);
        let o = PairOptions {
            k: 1,
            ..Default::default()
        };
        let pairs = select_pairs(&names, &o, || Ok::<_, ()>(global)).unwrap();
        assert_eq!(pairs, vec![(0, 1), (3, 4)]);
    }

    #[test]
    fn numbered_names_are_recognised() {
        assert!(names_are_numbered(&names(3)));
        assert!(!names_are_numbered(&["a1.jpg".into(), "b2.jpg".into()]));
        assert!(!names_are_numbered(&["cat.jpg".into(), "dog.jpg".into()]));
        assert!(!names_are_numbered(&["x1.jpg".into(), "x2.png".into()]));
    }
}
