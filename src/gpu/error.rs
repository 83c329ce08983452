//! Errors from the GPU side.

/// Why GPU work could not be done. Each says what to try instead.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No Vulkan, Metal or DX12 adapter: install a driver (on Debian, lavapipe comes in
    /// `mesa-vulkan-drivers`) or use the CPU backend.
    #[error(
        "no GPU adapter found ({0}); install a Vulkan driver (Debian: apt-get install mesa-vulkan-drivers) or use the CPU backend"
    )]
    NoAdapter(String),
    /// The adapter refused to open a device.
    #[error("the adapter {adapter} could not open a device: {message}")]
    RequestDevice { adapter: String, message: String },
    /// wgpu rejected a resource, pipeline or dispatch (a bug in this crate, or a limit).
    #[error("GPU validation error in {context}: {message}")]
    Validation { context: String, message: String },
    /// A buffer larger than the adapter allows in one binding.
    #[error(
        "{what} needs {requested} bytes in one storage binding, but the adapter allows {limit}"
    )]
    TooLarge {
        what: String,
        requested: u64,
        limit: u64,
    },
    /// The device ran out of memory for a buffer.
    #[error(
        "the GPU ran out of memory in {context}: {message}; try a smaller population or the CPU backend"
    )]
    OutOfMemory { context: String, message: String },
    /// The device was lost (driver reset, out of memory, or a hung kernel).
    #[error("the GPU device was lost: {0}")]
    DeviceLost(String),
    /// Waiting for the GPU timed out.
    #[error("the GPU did not finish {context} within {seconds} s")]
    Timeout { context: String, seconds: u64 },
    /// Reading results back failed.
    #[error("reading back {context} failed: {message}")]
    Readback { context: String, message: String },
}
