//! File formats: COLMAP's database and sparse models.
