//! The two Open Image Denoise calls the safe `oidn` crate does not offer, over its raw bindings
//! (`oidn::sys`): a CPU device with a set thread count, and the prefiltering of an auxiliary
//! image (the RT filter with the albedo or the normal as its only input, which the crate cannot
//! express: its filter always sets a colour image). This is the crate's second `unsafe`
//! boundary after `accel::embree`; every block carries a `SAFETY` note.

#![allow(unsafe_code)]

use std::ffi::CStr;

use oidn::sys::*;

/// A committed CPU device that runs on `threads` threads (0: all of the machine's).
pub(super) fn cpu_device(threads: usize) -> Result<oidn::Device, String> {
    // SAFETY: oidnNewDevice takes a device type and returns an owned handle or null.
    let raw = unsafe { oidnNewDevice(OIDNDeviceType_OIDN_DEVICE_TYPE_CPU) };
    if raw.is_null() {
        return Err(error_of(std::ptr::null_mut()).unwrap_or_else(|| "no CPU device".into()));
    }
    let n = i32::try_from(threads).unwrap_or(i32::MAX);
    // SAFETY: `raw` is a live, not yet committed device; the parameter names are NUL-terminated
    // literals. Committing it makes it the committed device `Device::from_raw` asks for, and the
    // `Device` then owns the handle (its Drop releases it, also on the error path below).
    // Threads are not pinned to cores (OIDN's default pins them), as the render's are not: on
    // a machine shared with other jobs pinned threads wait for their core.
    let device = unsafe {
        oidnSetDeviceInt(raw, c"numThreads".as_ptr(), n);
        oidnSetDeviceBool(raw, c"setAffinity".as_ptr(), false);
        oidnCommitDevice(raw);
        oidn::Device::from_raw(raw)
    };
    device.get_error().map_err(|e| e.to_string())?;
    Ok(device)
}

/// The library's version as `major.minor.patch`.
pub(super) fn version(device: &oidn::Device) -> String {
    // SAFETY: the device is live for the call (borrowed); "version" is a read-only integer
    // parameter of every device.
    let v = unsafe { oidnGetDeviceInt(device.raw(), c"version".as_ptr()) };
    format!("{}.{}.{}", v / 10000, v / 100 % 100, v % 100)
}

/// Denoise the auxiliary image `image` (RGB, row-major, `width × height`) in place: `which` is
/// `c"albedo"` or `c"normal"`, the input the RT filter then takes alone, at high quality.
pub(super) fn prefilter(
    device: &oidn::Device,
    which: &CStr,
    image: &mut [f32],
    width: usize,
    height: usize,
) -> Result<(), String> {
    assert_eq!(image.len(), 3 * width * height, "an RGB image of {width}x{height}");
    // SAFETY: the device is live for the whole function (borrowed); "RT" is a NUL-terminated
    // literal. The filter handle is released below on every path.
    let filter = unsafe { oidnNewFilter(device.raw(), c"RT".as_ptr()) };
    if filter.is_null() {
        return Err(error_of(device_raw(device)).unwrap_or_else(|| "oidnNewFilter failed".into()));
    }
    let ptr = image.as_mut_ptr().cast::<std::ffi::c_void>();
    // SAFETY: `ptr` points at `3 * width * height` f32s (asserted above), host memory that a CPU
    // device reads and writes directly; it stays borrowed mutably, so alive and unaliased, until
    // oidnExecuteFilter (synchronous) has returned, and the filter that holds it is released
    // before the borrow ends. Strides of 0 mean tightly packed FLOAT3 pixels. Input and output
    // may be the same image (OIDN's documented in-place prefiltering).
    unsafe {
        oidnSetSharedFilterImage(filter, which.as_ptr(), ptr, OIDNFormat_OIDN_FORMAT_FLOAT3, width, height, 0, 0, 0);
        oidnSetSharedFilterImage(
            filter,
            c"output".as_ptr(),
            ptr,
            OIDNFormat_OIDN_FORMAT_FLOAT3,
            width,
            height,
            0,
            0,
            0,
        );
        oidnSetFilterInt(filter, c"quality".as_ptr(), OIDNQuality_OIDN_QUALITY_HIGH);
        oidnCommitFilter(filter);
        oidnExecuteFilter(filter);
        oidnReleaseFilter(filter);
    }
    match error_of(device_raw(device)) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

fn device_raw(device: &oidn::Device) -> OIDNDevice {
    // SAFETY: the handle is only passed to oidnGetDeviceError and oidnNewFilter while `device`
    // is borrowed, so it is never used after the device is released.
    unsafe { device.raw() }
}

/// The error stored for this thread on `device` (null: errors of device creation), cleared.
fn error_of(device: OIDNDevice) -> Option<String> {
    let mut message: *const std::ffi::c_char = std::ptr::null();
    // SAFETY: `device` is live or null (both allowed); the message pointer is written by the
    // call and points at a NUL-terminated string valid until the next call on this device,
    // which is after it has been copied below.
    let code = unsafe { oidnGetDeviceError(device, &mut message) };
    if code == OIDNError_OIDN_ERROR_NONE {
        return None;
    }
    // SAFETY: see above; null is checked first.
    let text =
        if message.is_null() { String::new() } else { unsafe { CStr::from_ptr(message) }.to_string_lossy().into() };
    Some(if text.is_empty() { format!("error {code}") } else { text })
}
