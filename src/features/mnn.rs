//! XFeat's own matcher: mutual nearest neighbours of the descriptors by cosine similarity, kept
//! where the similarity exceeds a threshold (`XFeat.match`, min_cossim 0.82).

use candle_core::{Device, Tensor};

use super::xfeat::{XFeatFeatures, DESCRIPTOR_DIM};

/// Matches (index in `a`, index in `b`), sorted by the index in `a`.
pub fn mutual_nearest(
    a: &XFeatFeatures,
    b: &XFeatFeatures,
    min_cossim: f32,
) -> candle_core::Result<Vec<[u32; 2]>> {
    if a.is_empty() || b.is_empty() {
        return Ok(Vec::new());
    }
    let ta = Tensor::from_slice(&a.descriptors, (a.len(), DESCRIPTOR_DIM), &Device::Cpu)?;
    let tb = Tensor::from_slice(&b.descriptors, (b.len(), DESCRIPTOR_DIM), &Device::Cpu)?;
    let sim = ta.matmul(&tb.t()?)?;
    let best_b = sim.argmax(1)?.to_vec1::<u32>()?;
    let best_sim = sim.max(1)?.to_vec1::<f32>()?;
    let best_a = sim.argmax(0)?.to_vec1::<u32>()?;
    Ok(best_b
        .iter()
        .enumerate()
        .filter(|&(i, &j)| best_a[j as usize] as usize == i && best_sim[i] > min_cossim)
        .map(|(i, &j)| [i as u32, j])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn features(descriptors: Vec<[f32; 4]>) -> XFeatFeatures {
        let n = descriptors.len();
        XFeatFeatures {
            keypoints: vec![[1.0, 1.0]; n],
            scores: vec![1.0; n],
            descriptors: descriptors
                .iter()
                .flat_map(|d| {
                    let mut v = vec![0f32; DESCRIPTOR_DIM];
                    v[..4].copy_from_slice(d);
                    v
                })
                .collect(),
            image_size: (64, 64),
        }
    }

    #[test]
    fn keeps_mutual_pairs_above_the_threshold() {
        let a = features(vec![
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]);
        let b = features(vec![
            [0.0, 0.995, 0.0998, 0.0], // a1's match
            [0.98, 0.0, 0.0, 0.199],   // a0's match
            [0.0, 0.7, 0.714, 0.0],    // a2's nearest, but below 0.82
        ]);
        assert_eq!(mutual_nearest(&a, &b, 0.82).unwrap(), vec![[0, 1], [1, 0]]);
        assert_eq!(
            mutual_nearest(&a, &b, -1.0).unwrap(),
            vec![[0, 1], [1, 0], [2, 2]]
        );
        assert!(mutual_nearest(&a, &features(vec![]), 0.82)
            .unwrap()
            .is_empty());
    }
}
