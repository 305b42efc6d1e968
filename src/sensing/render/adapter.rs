//! Choosing the GPU adapter: the best hardware first, then Mesa's software rasterizers.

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
}
