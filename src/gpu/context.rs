//! Opening a headless device: the instance takes the primary backends only (Vulkan,
//! Metal, DX12; not GL, whose probe on Mesa machines only prints XDG_RUNTIME_DIR
//! noise), the adapter is chosen by the user or by type, and every call that waits on
//! the GPU has a timeout.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::GpuError;

/// Which adapter to open.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum AdapterChoice {
    /// Discrete GPU first, then integrated, virtual, and a CPU (software) adapter last.
    #[default]
    Auto,
    /// A CPU adapter (lavapipe) first: what tests use, so results match CI.
    PreferCpu,
    /// The first adapter whose name contains this text (case-insensitive).
    NameContains(String),
}

impl AdapterChoice {
    /// `FACEMORPH_ADAPTER`: `cpu`, `auto`, or a part of an adapter's name; `None` when
    /// unset or empty.
    pub fn from_env() -> Option<AdapterChoice> {
        let v = std::env::var("FACEMORPH_ADAPTER").ok()?;
        Some(match v.trim().to_ascii_lowercase().as_str() {
            "" => return None,
            "cpu" => AdapterChoice::PreferCpu,
            "auto" | "gpu" => AdapterChoice::Auto,
            other => AdapterChoice::NameContains(other.to_string()),
        })
    }
}

/// Options for [`GpuContext::new`].
#[derive(Debug, Clone)]
pub struct GpuOptions {
    pub adapter: AdapterChoice,
    /// How long one wait on the GPU may take before [`GpuError::Timeout`].
    pub timeout: Duration,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            adapter: AdapterChoice::from_env().unwrap_or_default(),
            timeout: Duration::from_secs(60),
        }
    }
}

/// A device and queue with what was learnt about the adapter. Made once and passed by
/// reference to every kernel (`&GpuContext`), so tests and callers can bring their own.
pub struct GpuContext {
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub timeout: Duration,
    lost: Arc<Mutex<Option<String>>>,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.describe())
            .finish()
    }
}

impl GpuContext {
    /// Opens a headless device on the adapter `options` asks for, with the adapter's
    /// own limits (lavapipe allows 128 MiB per storage binding; the WebGPU defaults
    /// would cap that lower).
    ///
    /// # Errors
    /// [`GpuError::NoAdapter`] when no adapter matches, [`GpuError::RequestDevice`] when
    /// it refuses a device.
    pub fn new(options: &GpuOptions) -> Result<GpuContext, GpuError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::PRIMARY;
        desc.flags = wgpu::InstanceFlags::from_build_config().with_env();
        let instance = wgpu::Instance::new(desc);
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::PRIMARY));
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        let rank = |a: &wgpu::Adapter| {
            use wgpu::DeviceType::*;
            let t = a.get_info().device_type;
            match (&options.adapter, t) {
                (AdapterChoice::PreferCpu, Cpu) => 0,
                (AdapterChoice::PreferCpu, _) => 1,
                (_, DiscreteGpu) => 0,
                (_, IntegratedGpu) => 1,
                (_, VirtualGpu) => 2,
                (_, Other) => 3,
                (_, Cpu) => 4,
            }
        };
        let adapter = match &options.adapter {
            AdapterChoice::NameContains(part) => adapters
                .into_iter()
                .find(|a| a.get_info().name.to_ascii_lowercase().contains(part))
                .ok_or_else(|| {
                    GpuError::NoAdapter(format!("none is named like '{part}'; found: {names:?}"))
                })?,
            _ => adapters
                .into_iter()
                .min_by_key(rank)
                .ok_or_else(|| GpuError::NoAdapter("no Vulkan, Metal or DX12 adapter".into()))?,
        };
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("facemorph"),
            // Timestamps let `bench` split a dispatch into its kernels; subgroups let
            // the morph share its loads. Both optional.
            required_features: adapter.features()
                & (wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::SUBGROUP),
            required_limits: adapter.limits(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::RequestDevice {
            adapter: info.name.clone(),
            message: e.to_string(),
        })?;
        let lost = Arc::new(Mutex::new(None));
        let lost_in = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            *lost_in.lock().expect("lost flag") = Some(format!("{reason:?}: {message}"));
        });
        Ok(GpuContext {
            adapter,
            device,
            queue,
            info,
            timeout: options.timeout,
            lost,
        })
    }

    /// One line naming the adapter: name, type, backend and driver.
    pub fn describe(&self) -> String {
        let i = &self.info;
        format!(
            "{} ({:?}, {:?}, driver {} {})",
            i.name, i.device_type, i.backend, i.driver, i.driver_info
        )
    }

    /// Whether the adapter is a software rasterizer on the CPU (lavapipe/llvmpipe), which
    /// shares its cores with the CPU evaluator.
    pub fn is_cpu(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Whether compute passes can write timestamps.
    pub fn has_timestamps(&self) -> bool {
        self.device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY)
    }

    /// Whether compute shaders have subgroup operations with at least `lanes` lanes
    /// in every subgroup.
    pub fn has_subgroups(&self, lanes: u32) -> bool {
        self.device.features().contains(wgpu::Features::SUBGROUP)
            && self.info.subgroup_min_size >= lanes
    }

    /// Why the device was lost, once it has been.
    pub fn lost_reason(&self) -> Option<String> {
        self.lost.lock().expect("lost flag").clone()
    }

    /// Largest storage buffer one binding may hold, bytes.
    pub fn max_storage_binding(&self) -> u64 {
        self.device.limits().max_storage_buffer_binding_size
    }

    /// Runs `f` inside validation and out-of-memory error scopes and turns a captured
    /// error into [`GpuError::Validation`] or [`GpuError::OutOfMemory`] naming
    /// `context` ([`GpuError::DeviceLost`] when the device is gone).
    ///
    /// # Errors
    /// The validation error, if any, or the one `f` returns.
    pub fn validated<T>(
        &self,
        context: &str,
        f: impl FnOnce() -> Result<T, GpuError>,
    ) -> Result<T, GpuError> {
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let memory = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let out = f();
        let oom = pollster::block_on(memory.pop());
        let invalid = pollster::block_on(validation.pop());
        // A lost device fails every call after it: name the cause, not the symptom.
        if let Some(reason) = self.lost_reason() {
            return Err(GpuError::DeviceLost(reason));
        }
        if let Some(e) = oom {
            return Err(GpuError::OutOfMemory {
                context: context.to_string(),
                message: e.to_string(),
            });
        }
        if let Some(e) = invalid {
            return Err(GpuError::Validation {
                context: context.to_string(),
                message: e.to_string(),
            });
        }
        out
    }

    /// Waits for `submission` with the context's timeout.
    ///
    /// # Errors
    /// [`GpuError::DeviceLost`] or [`GpuError::Timeout`].
    pub fn wait(&self, submission: wgpu::SubmissionIndex, context: &str) -> Result<(), GpuError> {
        let r = self.device.poll(wgpu::PollType::Wait {
            submission_index: Some(submission),
            timeout: Some(self.timeout),
        });
        if let Some(reason) = self.lost_reason() {
            return Err(GpuError::DeviceLost(reason));
        }
        match r {
            Ok(_) => Ok(()),
            Err(wgpu::PollError::Timeout) => Err(GpuError::Timeout {
                context: context.to_string(),
                seconds: self.timeout.as_secs(),
            }),
            Err(e) => Err(GpuError::DeviceLost(e.to_string())),
        }
    }

    /// Copies `size` bytes of `source` (which needs `COPY_SRC`) to the host.
    ///
    /// # Errors
    /// As [`GpuContext::wait`], and [`GpuError::Readback`] when mapping fails.
    pub fn read_back(
        &self,
        source: &wgpu::Buffer,
        size: u64,
        context: &str,
    ) -> Result<Vec<u8>, GpuError> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("facemorph readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("facemorph readback copy"),
            });
        enc.copy_buffer_to_buffer(source, 0, &staging, 0, size);
        let idx = self.queue.submit([enc.finish()]);
        let result = Arc::new(Mutex::new(None));
        let result_in = result.clone();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            *result_in.lock().expect("map result") = Some(r);
        });
        self.wait(idx, context)?;
        let mapped = result.lock().expect("map result").take();
        match mapped {
            Some(Ok(())) => {}
            Some(Err(e)) => {
                return Err(GpuError::Readback {
                    context: context.to_string(),
                    message: e.to_string(),
                });
            }
            None => {
                return Err(GpuError::Readback {
                    context: context.to_string(),
                    message: "the buffer was not mapped after the wait".into(),
                });
            }
        }
        let bytes = staging
            .get_mapped_range(..)
            .map_err(|e| GpuError::Readback {
                context: context.to_string(),
                message: e.to_string(),
            })?
            .to_vec();
        staging.unmap();
        Ok(bytes)
    }
}
