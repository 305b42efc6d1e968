//! The GPU: choosing the adapter (the best hardware first, then Mesa's software rasterizers),
//! opening its device, and keeping the errors it reports.

use std::sync::{Arc, Mutex};

use super::RenderError;

/// The environment variable that restricts the backend: `vulkan` or `gl`.
pub const BACKEND_ENV: &str = "SHOAL_WGPU_BACKEND";

/// What to install when no adapter is found.
pub(crate) const INSTALL_HINT: &str = "install a software rasterizer: \
     `apt-get install mesa-vulkan-drivers libvulkan1` (Vulkan, lavapipe) or \
     `apt-get install libegl1 libgl1-mesa-dri` (GL through EGL, llvmpipe); \
     or pick a backend with SHOAL_WGPU_BACKEND=vulkan|gl";

/// The backends to try, from `SHOAL_WGPU_BACKEND` (unset: every native backend).
pub(crate) fn backends_from_env() -> Result<wgpu::Backends, RenderError> {
    match std::env::var(BACKEND_ENV) {
        Err(std::env::VarError::NotPresent) => backends_from(None),
        Err(std::env::VarError::NotUnicode(_)) => Err(RenderError::Backend(format!(
            "{BACKEND_ENV} is not unicode; use vulkan or gl"
        ))),
        Ok(v) => backends_from(Some(&v)),
    }
}

/// The backends a `SHOAL_WGPU_BACKEND` value names (`None`: every native backend).
pub(crate) fn backends_from(value: Option<&str>) -> Result<wgpu::Backends, RenderError> {
    match value {
        None => Ok(wgpu::Backends::PRIMARY | wgpu::Backends::GL),
        Some(v) => match v.trim().to_ascii_lowercase().as_str() {
            "" | "auto" => Ok(wgpu::Backends::PRIMARY | wgpu::Backends::GL),
            "vulkan" | "vk" => Ok(wgpu::Backends::VULKAN),
            "gl" | "gles" | "opengl" => Ok(wgpu::Backends::GL),
            "metal" => Ok(wgpu::Backends::METAL),
            "dx12" => Ok(wgpu::Backends::DX12),
            other => Err(RenderError::Backend(format!(
                "{BACKEND_ENV}={other:?} is not a backend; use vulkan or gl"
            ))),
        },
    }
}

/// Rank of an adapter: lower is better. Hardware before software; Vulkan (lavapipe) before GL.
pub(crate) fn rank(device_type: wgpu::DeviceType, backend: wgpu::Backend) -> (u8, u8) {
    let device = match device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let backend = match backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        wgpu::Backend::Gl => 1,
        _ => 2,
    };
    (device, backend)
}

/// One line naming an adapter: name, backend, device type.
pub(crate) fn describe(info: &wgpu::AdapterInfo) -> String {
    format!(
        "{} ({:?}, {:?}{})",
        info.name,
        info.backend,
        info.device_type,
        if info.driver_info.is_empty() {
            String::new()
        } else {
            format!(", {}", info.driver_info)
        }
    )
}

/// Mesa warns on every start when `XDG_RUNTIME_DIR` is unset: point it at a private 0700 folder.
pub(crate) fn ensure_runtime_dir() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
            return;
        }
        if let Some(dir) = private_dir() {
            // Edition 2021: set_var is safe; done once, before any backend starts threads.
            std::env::set_var("XDG_RUNTIME_DIR", dir);
        }
    });
}

#[cfg(unix)]
fn private_dir() -> Option<std::path::PathBuf> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let uid = std::fs::metadata("/proc/self").map(|m| m.uid()).ok();
    let name = match uid {
        Some(uid) => format!("shoal-runtime-{uid}"),
        None => format!("shoal-runtime-pid{}", std::process::id()),
    };
    let dir = std::env::temp_dir().join(name);
    let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
    // Only a folder that is ours and private will do.
    let meta = std::fs::symlink_metadata(&dir).ok()?;
    let ours = uid.is_none_or(|u| meta.uid() == u);
    (meta.is_dir() && ours && meta.permissions().mode() & 0o777 == 0o700).then_some(dir)
}

#[cfg(not(unix))]
fn private_dir() -> Option<std::path::PathBuf> {
    None
}

/// An open device and what the renderer needs to know about its adapter.
pub(super) struct Gpu {
    /// The adapter's name, backend, device type and driver.
    pub info: wgpu::AdapterInfo,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// The device's errors, kept for the next [`ErrorSink::take`].
    pub errors: ErrorSink,
    /// Format of the linear-light scene the lens pass resamples: `Rgba16Float` where the adapter
    /// can render to it and filter it, else `Rgba8Unorm`.
    pub linear_format: wgpu::TextureFormat,
    /// Whether the adapter can render to the lens map's format (not GL): else the map is
    /// computed on the CPU and uploaded ([`super::textures::lens_map_texels`]).
    pub lens_map_drawn: bool,
}

impl Gpu {
    /// Opens the best device on `backends` (see [`open_device`]) and keeps its errors.
    pub fn open(backends: wgpu::Backends) -> Result<Self, RenderError> {
        let (adapter, device, queue) = open_device(backends)?;
        let errors = ErrorSink::install(&device);
        let info = adapter.get_info();
        let linear_format = linear_format(&adapter);
        let lens_map_drawn = adapter
            .get_texture_format_features(super::textures::LENS_MAP_FORMAT)
            .allowed_usages
            .contains(wgpu::TextureUsages::RENDER_ATTACHMENT);
        Ok(Self {
            info,
            device,
            queue,
            errors,
            linear_format,
            lens_map_drawn,
        })
    }
}

/// Picks the adapter and opens its device: best ranked first, the next if one refuses.
fn open_device(
    backends: wgpu::Backends,
) -> Result<(wgpu::Adapter, wgpu::Device, wgpu::Queue), RenderError> {
    ensure_runtime_dir();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = backends;
    let instance = wgpu::Instance::new(desc);
    let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
    if adapters.is_empty() {
        return Err(RenderError::NoAdapter {
            tried: format!("{backends:?}"),
        });
    }
    adapters.sort_by_key(|a| {
        let info = a.get_info();
        rank(info.device_type, info.backend)
    });
    let mut refusals = Vec::new();
    for a in adapters {
        let request = wgpu::DeviceDescriptor {
            label: Some("shoal camera"),
            required_limits: a.limits(),
            ..Default::default()
        };
        match pollster::block_on(a.request_device(&request)) {
            Ok((device, queue)) => return Ok((a, device, queue)),
            Err(e) => refusals.push(format!("{}: {e}", describe(&a.get_info()))),
        }
    }
    Err(RenderError::Device(refusals.join("; ")))
}

/// The linear-light scene format `adapter` supports (see [`Gpu::linear_format`]).
fn linear_format(adapter: &wgpu::Adapter) -> wgpu::TextureFormat {
    let f = adapter.get_texture_format_features(wgpu::TextureFormat::Rgba16Float);
    let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
    if f.allowed_usages.contains(usage)
        && f.flags
            .contains(wgpu::TextureFormatFeatureFlags::FILTERABLE)
    {
        wgpu::TextureFormat::Rgba16Float
    } else {
        wgpu::TextureFormat::Rgba8Unorm
    }
}

/// The first error the device reported since the last [`ErrorSink::take`] (wgpu's default
/// handler would panic instead).
pub(super) struct ErrorSink(Arc<Mutex<Option<String>>>);

impl ErrorSink {
    /// Routes `device`'s uncaptured errors here, keeping the first.
    fn install(device: &wgpu::Device) -> Self {
        let errors = Arc::new(Mutex::new(None::<String>));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut slot) = sink.lock() {
                slot.get_or_insert_with(|| e.to_string());
            }
        }));
        Self(errors)
    }

    /// The kept error as a [`RenderError::Gpu`], if any (and forgets it).
    pub fn take(&self) -> Result<(), RenderError> {
        match self.0.lock().ok().and_then(|mut e| e.take()) {
            Some(e) => Err(RenderError::Gpu(e)),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backend_names_parse_and_unknown_ones_are_errors() {
        assert_eq!(
            backends_from(Some("vulkan")).unwrap(),
            wgpu::Backends::VULKAN
        );
        assert_eq!(backends_from(Some(" GL ")).unwrap(), wgpu::Backends::GL);
        assert!(backends_from(None)
            .unwrap()
            .contains(wgpu::Backends::VULKAN | wgpu::Backends::GL));
        let e = backends_from(Some("cuda")).unwrap_err().to_string();
        assert!(e.contains("vulkan or gl"), "{e}");
    }

    #[test]
    fn software_adapters_rank_after_hardware_and_vulkan_before_gl() {
        let gpu_gl = rank(wgpu::DeviceType::DiscreteGpu, wgpu::Backend::Gl);
        let lavapipe = rank(wgpu::DeviceType::Cpu, wgpu::Backend::Vulkan);
        let llvmpipe = rank(wgpu::DeviceType::Cpu, wgpu::Backend::Gl);
        assert!(gpu_gl < lavapipe && lavapipe < llvmpipe);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn no_adapter_is_an_error_that_says_how_to_fix_it() {
        // Linux has no Metal adapter: the same path as a machine without any driver.
        let e = open_device(wgpu::Backends::METAL).map(|_| ()).unwrap_err();
        assert!(matches!(e, RenderError::NoAdapter { .. }), "{e}");
        assert!(e.to_string().contains("mesa-vulkan-drivers"), "{e}");
    }
}
