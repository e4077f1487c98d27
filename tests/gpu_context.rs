//! GpuContext on whatever adapter this machine has (lavapipe in CI).

use std::collections::HashMap;

use glomesh::gpu::{GpuContext, GpuError, GpuOptions};

/// lavapipe warns when XDG_RUNTIME_DIR is unset; point it at a temp dir before any wgpu call.
fn quiet_lavapipe() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
            std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
        }
    });
}

fn lookup(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
    let map: HashMap<String, String> = pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    move |key| map.get(key).cloned()
}

#[test]
fn default_adapter_report_matches_device_features() {
    quiet_lavapipe();
    let ctx = GpuContext::with_options(&GpuOptions::default()).expect("an adapter (lavapipe)");
    let report = ctx.report();
    println!(
        "{}",
        serde_json::to_string_pretty(&report).expect("report serialises")
    );

    let info = ctx.adapter_info();
    let device_features = ctx.device().features();
    assert_eq!(report.name, info.name);
    assert_eq!(report.backend, info.backend.to_str());
    assert_eq!(
        report.features.f32_atomics,
        device_features.contains(wgpu::Features::SHADER_FLOAT32_ATOMIC)
    );
    assert_eq!(
        report.features.subgroups,
        device_features.contains(wgpu::Features::SUBGROUP)
    );
    assert_eq!(
        report.features.timestamps,
        device_features.contains(wgpu::Features::TIMESTAMP_QUERY)
    );
    assert_eq!(
        report.features.u64_atomic_min_max,
        device_features
            .contains(wgpu::Features::SHADER_INT64 | wgpu::Features::SHADER_INT64_ATOMIC_MIN_MAX)
    );
    // Probing requests everything the adapter offers of the three.
    let adapter_features = ctx.adapter().features();
    assert_eq!(
        report.features.subgroups,
        adapter_features.contains(wgpu::Features::SUBGROUP)
    );
    assert_eq!(
        report.limits.max_storage_buffer_binding_size,
        ctx.device().limits().max_storage_buffer_binding_size
    );
    assert_eq!(
        report.limits.max_storage_buffer_binding_size,
        ctx.adapter().limits().max_storage_buffer_binding_size
    );
    assert!(report.limits.max_compute_invocations_per_workgroup >= 256);
    assert!(report.limits.max_compute_workgroup_storage_size >= 16384);
    assert_eq!(ctx.syncs(), 0, "creating a context must not sync");

    // This machine has no GPU: the automatic choice must be Mesa's lavapipe on Vulkan, which
    // offers f32 atomics and subgroups of size 8 (measured, see DESIGN.md).
    if info.name.contains("llvmpipe") {
        assert_eq!(report.backend, "vulkan");
        assert_eq!(report.device_type, "Cpu");
        assert!(report.features.f32_atomics);
        assert!(report.features.subgroups);
        assert!(report.features.u64_atomic_min_max);
        assert!(report.features.subgroup_min_size >= 4);
        assert!(report.features.subgroup_min_size <= report.features.subgroup_max_size);
    }
}

#[test]
fn adapter_chosen_by_name_substring_case_insensitively() {
    quiet_lavapipe();
    let auto = GpuContext::with_options(&GpuOptions::default()).expect("an adapter");
    let name = auto.adapter_info().name.clone();
    // A middle slice of the name in upper case must still find it.
    let chars: Vec<char> = name.chars().collect();
    let part: String = chars[chars.len() / 4..(3 * chars.len() / 4).max(1)]
        .iter()
        .collect::<String>()
        .trim()
        .to_uppercase();
    let options = GpuOptions::from_lookup(lookup(&[("GLOMESH_ADAPTER", &part)])).expect("parses");
    assert_eq!(options.adapter_name.as_deref(), Some(part.as_str()));
    let picked = GpuContext::with_options(&options).expect("adapter by name");
    assert!(picked.adapter_info().name.to_uppercase().contains(&part));
}

#[test]
fn nonsense_adapter_name_gives_a_clear_error() {
    quiet_lavapipe();
    let options = GpuOptions::from_lookup(lookup(&[("GLOMESH_ADAPTER", "no-such-gpu-9000")]))
        .expect("parses");
    let error = match GpuContext::with_options(&options) {
        Ok(ctx) => panic!("picked {:?}", ctx.adapter_info().name),
        Err(error) => error,
    };
    assert!(
        matches!(error, GpuError::AdapterNotFound { .. }),
        "{error:?}"
    );
    let message = error.to_string();
    println!("{message}");
    assert!(message.contains("GLOMESH_ADAPTER"), "{message}");
    assert!(message.contains("no-such-gpu-9000"), "{message}");
    assert!(message.contains("mesa-vulkan-drivers"), "{message}");
}

#[test]
fn no_adapter_message_names_packages_and_overrides() {
    let message = GpuError::NoAdapter {
        backends: "VULKAN".into(),
    }
    .to_string();
    for needle in [
        "mesa-vulkan-drivers",
        "libvulkan1",
        "GLOMESH_ADAPTER",
        "WGPU_BACKEND",
    ] {
        assert!(message.contains(needle), "{needle} missing from: {message}");
    }
}

#[test]
fn backend_env_is_parsed_by_wgpu_names() {
    let vulkan = GpuOptions::from_lookup(lookup(&[("WGPU_BACKEND", "Vulkan")])).expect("parses");
    assert_eq!(vulkan.backends, Some(wgpu::Backends::VULKAN));
    let both = GpuOptions::from_lookup(lookup(&[("WGPU_BACKEND", "vk, gl")])).expect("parses");
    assert_eq!(
        both.backends,
        Some(wgpu::Backends::VULKAN | wgpu::Backends::GL)
    );
    let unset = GpuOptions::from_lookup(lookup(&[("WGPU_BACKEND", "  ")])).expect("parses");
    assert_eq!(unset, GpuOptions::default());
    let bad = GpuOptions::from_lookup(lookup(&[("WGPU_BACKEND", "glide")]));
    assert!(matches!(bad, Err(GpuError::InvalidBackend(ref b)) if b == "glide"));
}

#[test]
fn vulkan_backend_restriction_is_honoured() {
    quiet_lavapipe();
    let options = GpuOptions {
        adapter_name: None,
        backends: Some(wgpu::Backends::VULKAN),
    };
    let ctx = GpuContext::with_options(&options).expect("a Vulkan adapter (lavapipe)");
    assert_eq!(ctx.adapter_info().backend, wgpu::Backend::Vulkan);
}

#[test]
fn readback_round_trips_and_counts_one_sync() {
    quiet_lavapipe();
    let ctx = GpuContext::with_options(&GpuOptions::default()).expect("an adapter");
    let values: Vec<u32> = (0..1001).map(|i| i * 7 + 3).collect();
    let buffer = ctx.storage_buffer_from_slice("values", &values, wgpu::BufferUsages::empty());
    let other =
        ctx.storage_buffer_from_slice("other", &[1.5f32, -2.0], wgpu::BufferUsages::empty());
    let before = ctx.syncs();
    let back: Vec<u32> = ctx
        .read_buffer(&buffer, values.len() as u64)
        .expect("readback");
    assert_eq!(back, values);
    assert_eq!(ctx.syncs(), before + 1);
    let reads = ctx
        .submit_and_read::<f32>(ctx.encoder("two"), &[(&other, 2), (&other, 1)])
        .expect("two reads");
    assert_eq!(reads, vec![vec![1.5, -2.0], vec![1.5]]);
    assert_eq!(ctx.syncs(), before + 2, "several reads share one sync");
}

#[test]
fn invalid_wgsl_is_an_error_not_a_panic() {
    quiet_lavapipe();
    let ctx = GpuContext::with_options(&GpuOptions::default()).expect("an adapter");
    let result = ctx.compute_pipeline("broken", "fn main( {", "main");
    assert!(matches!(result, Err(GpuError::Shader { .. })), "{result:?}");
}
