//! The GL backend on its own test binary: llvmpipe's GL driver stalls for minutes when it runs
//! in the same process at the same time as lavapipe Vulkan work (measured: 230 s in parallel with
//! the Vulkan scan tests, 0.2 s alone), and cargo runs test binaries one after another.

use glomesh::gpu::prefix_sum::scan_exclusive_cpu;
use glomesh::gpu::{GpuContext, GpuOptions, PrefixSum, PrefixSumError, ScanVariant};

/// The GL backend (llvmpipe under EGL here) has no subgroups: the portable path must still be
/// exact there and the subgroup path refused. Skipped where no GL adapter exists.
#[test]
fn gl_backend_runs_portable_scan() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let options = GpuOptions {
        adapter_name: None,
        backends: Some(wgpu::Backends::GL),
    };
    let ctx = match GpuContext::with_options(&options) {
        Ok(ctx) => ctx,
        Err(error) => {
            println!("no GL adapter, skipped: {error}");
            return;
        }
    };
    println!("GL adapter: {:?}", ctx.report());
    assert_eq!(ctx.adapter_info().backend, wgpu::Backend::Gl);
    assert_eq!(
        ScanVariant::best_for(&ctx) == ScanVariant::Subgroup,
        ctx.features().subgroups
    );
    let scan = PrefixSum::with_variant(&ctx, ScanVariant::Portable).expect("pipelines");
    let input: Vec<u32> = (0..5000u32)
        .map(|i| i.wrapping_mul(2_654_435_761) >> 20)
        .collect();
    let (gpu, total) = scan.scan_exclusive_vec(&ctx, &input).expect("scan");
    assert_eq!((gpu, total), scan_exclusive_cpu(&input));
    if !ctx.features().subgroups {
        assert!(matches!(
            PrefixSum::with_variant(&ctx, ScanVariant::Subgroup),
            Err(PrefixSumError::SubgroupsUnavailable { .. })
        ));
    }
}
