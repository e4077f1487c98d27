//! One headless wgpu device for the whole program: adapter choice, feature probing, buffer and
//! pipeline helpers, and a count of CPU↔GPU synchronisations.
//!
//! Adapter choice, in order:
//! 1. `GLOMESH_ADAPTER` set: the first adapter whose name contains it (case-insensitive), or an
//!    error listing the adapters that do exist.
//! 2. Otherwise hardware first (discrete, integrated, virtual, other), then a software rasterizer
//!    (Mesa lavapipe reports device type `Cpu`). Within a type, native backends (Vulkan, Metal,
//!    DX12) beat GL, which lacks f32 atomics and subgroups on the drivers we measured.
//!
//! `WGPU_BACKEND` (a comma list: vulkan, gl, metal, dx12) restricts the backends searched; it is
//! parsed with wgpu's own `Backends::from_comma_list`.

use std::sync::atomic::{AtomicU64, Ordering};

use serde::Serialize;
use wgpu::util::DeviceExt;

/// Environment variable: case-insensitive substring of the adapter name to use.
pub const ADAPTER_ENV: &str = "GLOMESH_ADAPTER";
/// Environment variable (wgpu's own): comma list of backends to search.
pub const BACKEND_ENV: &str = "WGPU_BACKEND";

/// Why no usable GPU context could be made.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no GPU adapter found (backends searched: {backends}). Install a Vulkan driver; without a GPU \
         use Mesa's software one: `apt-get install mesa-vulkan-drivers libvulkan1`. \
         Override the choice with {ADAPTER_ENV}=<part of the adapter name> or \
         {BACKEND_ENV}=vulkan|gl|metal|dx12"
    )]
    NoAdapter { backends: String },
    #[error(
        "{ADAPTER_ENV}={wanted:?} matches no adapter; available: [{available}]. Unset it to choose \
         automatically, or install `mesa-vulkan-drivers libvulkan1` for the software adapter \
         (lavapipe, named \"llvmpipe\")"
    )]
    AdapterNotFound { wanted: String, available: String },
    #[error("{BACKEND_ENV}={0:?} names no known backend; use vulkan, gl, metal or dx12 (comma-separated)")]
    InvalidBackend(String),
    #[error("adapter {adapter:?} refused to create a device: {source}")]
    RequestDevice {
        adapter: String,
        #[source]
        source: wgpu::RequestDeviceError,
    },
    #[error("shader {label:?} failed validation: {message}")]
    Shader { label: String, message: String },
    #[error("reading buffer {label:?} back from the GPU failed: {message}")]
    Readback { label: String, message: String },
    #[error("waiting for the GPU failed: {0}")]
    Poll(#[from] wgpu::PollError),
    /// A kernel given more elements than its buffer holds (the message names both).
    #[error("{0}")]
    Buffer(String),
}

/// How to choose the adapter. `Default` searches all backends and chooses automatically.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GpuOptions {
    /// Case-insensitive substring of the adapter name; `None` = automatic choice. Source: env
    /// `GLOMESH_ADAPTER`.
    pub adapter_name: Option<String>,
    /// Backends to search; `None` = all that wgpu was built with. Source: env `WGPU_BACKEND`.
    pub backends: Option<wgpu::Backends>,
}

impl GpuOptions {
    /// Options from the process environment (`GLOMESH_ADAPTER`, `WGPU_BACKEND`).
    pub fn from_env() -> Result<Self, GpuError> {
        Self::from_lookup(|key| std::env::var(key).ok())
    }

    /// Options from any key → value lookup (the environment, or a map in tests). Empty values
    /// count as unset.
    pub fn from_lookup(lookup: impl Fn(&str) -> Option<String>) -> Result<Self, GpuError> {
        let non_empty = |key| lookup(key).filter(|value: &String| !value.trim().is_empty());
        let backends = match non_empty(BACKEND_ENV) {
            None => None,
            Some(text) => {
                let parsed = wgpu::Backends::from_comma_list(&text);
                if parsed.is_empty() {
                    return Err(GpuError::InvalidBackend(text));
                }
                Some(parsed)
            }
        };
        Ok(Self {
            adapter_name: non_empty(ADAPTER_ENV).map(|name| name.trim().to_string()),
            backends,
        })
    }
}

/// Optional features we probed for and, where present, enabled on the device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct GpuFeatures {
    /// `SHADER_FLOAT32_ATOMIC`: atomic add on f32 in storage buffers (gradient accumulation).
    pub f32_atomics: bool,
    /// `SUBGROUP`: subgroup (warp/wave) operations in compute shaders.
    pub subgroups: bool,
    /// Smallest subgroup size the adapter may use (from `AdapterInfo`).
    pub subgroup_min_size: u32,
    /// Largest subgroup size the adapter may use (from `AdapterInfo`).
    pub subgroup_max_size: u32,
    /// `TIMESTAMP_QUERY`: GPU timestamps at pass boundaries.
    pub timestamps: bool,
    /// `SHADER_INT64` + `SHADER_INT64_ATOMIC_MIN_MAX`: `atomicMin`/`atomicMax` on `u64` in
    /// storage buffers (the mesh rasterizer's one-pass depth-and-id visibility; lavapipe has
    /// it, llvmpipe GL does not).
    pub u64_atomic_min_max: bool,
}

/// The device limits that our kernels size themselves by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct GpuLimits {
    pub max_buffer_size: u64,
    pub max_storage_buffer_binding_size: u64,
    pub max_storage_buffers_per_shader_stage: u32,
    pub max_compute_workgroup_storage_size: u32,
    pub max_compute_invocations_per_workgroup: u32,
    pub max_compute_workgroup_size_x: u32,
    pub max_compute_workgroups_per_dimension: u32,
    pub min_uniform_buffer_offset_alignment: u32,
    pub min_storage_buffer_offset_alignment: u32,
}

impl From<&wgpu::Limits> for GpuLimits {
    fn from(limits: &wgpu::Limits) -> Self {
        Self {
            max_buffer_size: limits.max_buffer_size,
            max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
            max_storage_buffers_per_shader_stage: limits.max_storage_buffers_per_shader_stage,
            max_compute_workgroup_storage_size: limits.max_compute_workgroup_storage_size,
            max_compute_invocations_per_workgroup: limits.max_compute_invocations_per_workgroup,
            max_compute_workgroup_size_x: limits.max_compute_workgroup_size_x,
            max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
            min_uniform_buffer_offset_alignment: limits.min_uniform_buffer_offset_alignment,
            min_storage_buffer_offset_alignment: limits.min_storage_buffer_offset_alignment,
        }
    }
}

/// What was chosen, for logs and `report.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct AdapterReport {
    pub name: String,
    /// e.g. "vulkan", "gl".
    pub backend: String,
    /// e.g. "DiscreteGpu", "Cpu".
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
    pub features: GpuFeatures,
    pub limits: GpuLimits,
}

/// The wgpu device and queue plus what we learned about them.
pub struct GpuContext {
    adapter: wgpu::Adapter,
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    features: GpuFeatures,
    limits: wgpu::Limits,
    syncs: AtomicU64,
}

/// Lower is preferred: hardware before software, native backends before GL.
fn adapter_rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let device_rank = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    let backend_rank = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        wgpu::Backend::Gl => 1,
        _ => 2,
    };
    (device_rank, backend_rank)
}

impl GpuContext {
    /// A context chosen by the process environment (see the module docs).
    pub fn new() -> Result<Self, GpuError> {
        Self::with_options(&GpuOptions::from_env()?)
    }

    /// A context chosen by explicit options (ignores the environment).
    pub fn with_options(options: &GpuOptions) -> Result<Self, GpuError> {
        let backends = options.backends.unwrap_or(wgpu::Backends::all());
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        // The noop backend is a test double, never a real choice.
        adapters.retain(|adapter| adapter.get_info().backend != wgpu::Backend::Noop);

        let adapter = match &options.adapter_name {
            Some(wanted) => {
                let wanted_lower = wanted.to_lowercase();
                // Among matches (the same driver may appear under Vulkan and GL), the usual order.
                let best = adapters
                    .iter()
                    .enumerate()
                    .filter(|(_, a)| a.get_info().name.to_lowercase().contains(&wanted_lower))
                    .min_by_key(|(_, a)| adapter_rank(&a.get_info()))
                    .map(|(index, _)| index);
                match best {
                    Some(index) => adapters.swap_remove(index),
                    None => {
                        let available = adapters
                            .iter()
                            .map(|a| {
                                let info = a.get_info();
                                format!("{:?} ({})", info.name, info.backend)
                            })
                            .collect::<Vec<_>>()
                            .join(", ");
                        return Err(GpuError::AdapterNotFound {
                            wanted: wanted.clone(),
                            available,
                        });
                    }
                }
            }
            None => {
                adapters.sort_by_key(|a| adapter_rank(&a.get_info()));
                if adapters.is_empty() {
                    return Err(GpuError::NoAdapter {
                        backends: format!("{backends:?}"),
                    });
                }
                adapters.swap_remove(0)
            }
        };
        Self::from_adapter(adapter)
    }

    fn from_adapter(adapter: wgpu::Adapter) -> Result<Self, GpuError> {
        let info = adapter.get_info();
        let wanted = wgpu::Features::SHADER_FLOAT32_ATOMIC
            | wgpu::Features::SUBGROUP
            | wgpu::Features::TIMESTAMP_QUERY;
        let int64_atomics =
            wgpu::Features::SHADER_INT64 | wgpu::Features::SHADER_INT64_ATOMIC_MIN_MAX;
        let mut required_features = adapter.features() & wanted;
        // Both or neither: u64 atomics need the u64 type.
        if adapter.features().contains(int64_atomics) {
            required_features |= int64_atomics;
        }
        // The adapter's own limits: our kernels size buffers and workgroups by them, and the
        // WebGPU defaults (128 MiB storage binding) would cap scans and splat counts needlessly.
        let limits = adapter.limits();
        let descriptor = wgpu::DeviceDescriptor {
            label: Some("glomesh"),
            required_features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) =
            pollster::block_on(adapter.request_device(&descriptor)).map_err(|source| {
                GpuError::RequestDevice {
                    adapter: info.name.clone(),
                    source,
                }
            })?;
        let features = GpuFeatures {
            f32_atomics: required_features.contains(wgpu::Features::SHADER_FLOAT32_ATOMIC),
            subgroups: required_features.contains(wgpu::Features::SUBGROUP),
            subgroup_min_size: info.subgroup_min_size,
            subgroup_max_size: info.subgroup_max_size,
            timestamps: required_features.contains(wgpu::Features::TIMESTAMP_QUERY),
            u64_atomic_min_max: required_features.contains(int64_atomics),
        };
        log::info!(
            "GPU adapter {:?} ({}, {:?}, driver {:?} {:?}); features {:?}",
            info.name,
            info.backend,
            info.device_type,
            info.driver,
            info.driver_info,
            features
        );
        log::info!(
            "GPU limits: storage binding {} B, buffer {} B, workgroup storage {} B, \
             {} invocations/workgroup, {} workgroups/dimension",
            limits.max_storage_buffer_binding_size,
            limits.max_buffer_size,
            limits.max_compute_workgroup_storage_size,
            limits.max_compute_invocations_per_workgroup,
            limits.max_compute_workgroups_per_dimension
        );
        Ok(Self {
            adapter,
            device,
            queue,
            info,
            features,
            limits,
            syncs: AtomicU64::new(0),
        })
    }

    pub fn adapter(&self) -> &wgpu::Adapter {
        &self.adapter
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// The probed optional features (those that are `true` are enabled on the device).
    pub fn features(&self) -> GpuFeatures {
        self.features
    }

    /// The limits the device was created with (the adapter's own).
    pub fn limits(&self) -> &wgpu::Limits {
        &self.limits
    }

    pub fn report(&self) -> AdapterReport {
        AdapterReport {
            name: self.info.name.clone(),
            backend: self.info.backend.to_str().to_string(),
            device_type: format!("{:?}", self.info.device_type),
            driver: self.info.driver.clone(),
            driver_info: self.info.driver_info.clone(),
            features: self.features,
            limits: GpuLimits::from(&self.limits),
        }
    }

    /// How many times the CPU has waited for the GPU through this context so far.
    pub fn syncs(&self) -> u64 {
        self.syncs.load(Ordering::Relaxed)
    }

    /// A storage buffer holding `data`, with `extra_usage` added to `STORAGE | COPY_SRC | COPY_DST`.
    pub fn storage_buffer_from_slice<T: bytemuck::Pod>(
        &self,
        label: &str,
        data: &[T],
        extra_usage: wgpu::BufferUsages,
    ) -> wgpu::Buffer {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        // wgpu rejects zero-sized bindings; keep one element's worth so empty inputs still bind.
        let padded;
        let contents = if bytes.is_empty() {
            padded = [0u8; 4];
            &padded[..]
        } else {
            bytes
        };
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: Self::storage_usage() | extra_usage,
            })
    }

    /// A zero-filled storage buffer of `size_bytes` (at least 4) with `STORAGE | COPY_SRC |
    /// COPY_DST | extra_usage`.
    pub fn storage_buffer_zeroed(
        &self,
        label: &str,
        size_bytes: u64,
        extra_usage: wgpu::BufferUsages,
    ) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size_bytes.max(4).next_multiple_of(4),
            usage: Self::storage_usage() | extra_usage,
            mapped_at_creation: false,
        })
    }

    fn storage_usage() -> wgpu::BufferUsages {
        wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST
    }

    /// A compute pipeline for `entry_point` of WGSL `source`, bind group layouts derived from the
    /// shader. Validation errors come back as `GpuError::Shader` instead of wgpu's panic.
    pub fn compute_pipeline(
        &self,
        label: &str,
        source: &str,
        entry_point: &str,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        let module = self.shader_module(label, source)?;
        self.compute_pipeline_from_module(label, &module, entry_point)
    }

    /// A validated WGSL shader module.
    pub fn shader_module(&self, label: &str, source: &str) -> Result<wgpu::ShaderModule, GpuError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
        match pollster::block_on(scope.pop()) {
            None => Ok(module),
            Some(error) => Err(GpuError::Shader {
                label: label.to_string(),
                message: error.to_string(),
            }),
        }
    }

    /// A compute pipeline for one entry point of an already-created module.
    pub fn compute_pipeline_from_module(
        &self,
        label: &str,
        module: &wgpu::ShaderModule,
        entry_point: &str,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module,
                entry_point: Some(entry_point),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                cache: None,
            });
        match pollster::block_on(scope.pop()) {
            None => Ok(pipeline),
            Some(error) => Err(GpuError::Shader {
                label: format!("{label}::{entry_point}"),
                message: error.to_string(),
            }),
        }
    }

    /// A new command encoder on this device.
    pub fn encoder(&self, label: &str) -> wgpu::CommandEncoder {
        self.device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
    }

    /// Submit `encoder` and wait for the GPU to finish it: one sync.
    pub fn submit_and_wait(&self, encoder: wgpu::CommandEncoder) -> Result<(), GpuError> {
        self.queue.submit([encoder.finish()]);
        self.device.poll(wgpu::PollType::wait_indefinitely())?;
        self.syncs.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    /// Append copies of the first `count` elements of each buffer to `encoder`, submit it, and
    /// read them back: one sync for all of the encoder's work and all the reads together.
    pub fn submit_and_read<T: bytemuck::Pod>(
        &self,
        mut encoder: wgpu::CommandEncoder,
        reads: &[(&wgpu::Buffer, u64)],
    ) -> Result<Vec<Vec<T>>, GpuError> {
        let element = std::mem::size_of::<T>() as u64;
        let staging: Vec<(wgpu::Buffer, u64)> = reads
            .iter()
            .map(|&(source, count)| {
                let bytes = count * element;
                // Copies must be multiples of 4 bytes; round up and trim after mapping.
                let copy_bytes = bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
                let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("glomesh readback"),
                    size: copy_bytes.max(wgpu::COPY_BUFFER_ALIGNMENT),
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                if copy_bytes > 0 {
                    encoder.copy_buffer_to_buffer(source, 0, &buffer, 0, copy_bytes);
                }
                (buffer, bytes)
            })
            .collect();
        self.queue.submit([encoder.finish()]);

        let (sender, receiver) = std::sync::mpsc::channel();
        for (index, (buffer, _)) in staging.iter().enumerate() {
            let sender = sender.clone();
            buffer
                .slice(..)
                .map_async(wgpu::MapMode::Read, move |result| {
                    // The receiver outlives the poll below; a failed send only means we already gave up.
                    let _ = sender.send((index, result));
                });
        }
        drop(sender);
        self.device.poll(wgpu::PollType::wait_indefinitely())?;
        self.syncs.fetch_add(1, Ordering::Relaxed);
        for (index, result) in receiver.iter() {
            result.map_err(|error| GpuError::Readback {
                label: reads[index].0.label_string(),
                message: error.to_string(),
            })?;
        }

        staging
            .iter()
            .zip(reads)
            .map(|((buffer, bytes), (source, _))| {
                let view =
                    buffer
                        .slice(..)
                        .get_mapped_range()
                        .map_err(|error| GpuError::Readback {
                            label: source.label_string(),
                            message: error.to_string(),
                        })?;
                // Copy through bytes: the mapped range need not be aligned for T.
                let mut out = vec![T::zeroed(); (*bytes / element) as usize];
                bytemuck::cast_slice_mut::<T, u8>(&mut out)
                    .copy_from_slice(&view[..*bytes as usize]);
                drop(view);
                buffer.unmap();
                Ok(out)
            })
            .collect()
    }

    /// Read the first `count` elements of `buffer` (one sync).
    pub fn read_buffer<T: bytemuck::Pod>(
        &self,
        buffer: &wgpu::Buffer,
        count: u64,
    ) -> Result<Vec<T>, GpuError> {
        let encoder = self.encoder("glomesh read_buffer");
        let mut reads = self.submit_and_read::<T>(encoder, &[(buffer, count)])?;
        Ok(reads.pop().unwrap_or_default())
    }
}

/// A bind-group entry binding all of `buffer`.
pub fn buffer_entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

/// Workgroup grid `(x, y)` covering `workgroups`, folding into y beyond the per-dimension limit
/// (kernels index `gid.x + gid.y · x · workgroup_size`).
pub fn workgroup_grid(workgroups: u32, max_per_dimension: u32) -> (u32, u32) {
    if workgroups <= max_per_dimension {
        (workgroups, 1)
    } else {
        let y = workgroups.div_ceil(max_per_dimension);
        (workgroups.div_ceil(y), y)
    }
}

/// Buffer labels for error messages.
trait LabelString {
    fn label_string(&self) -> String;
}

impl LabelString for wgpu::Buffer {
    fn label_string(&self) -> String {
        format!("{:?}", self)
    }
}
