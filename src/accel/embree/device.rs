//! An Embree device with its error callback registered once.
//!
//! Embree reports errors through a callback instead of return values. [`Device`]
//! registers one at creation that records the first error message in a mutex owned
//! by the device; [`Device::check`] turns a recorded error into
//! [`Error::Runtime`]. Only construction code (building and committing scenes)
//! checks; queries never poll.

use super::sys;
use crate::{Error, Result};
use std::ffi::{c_char, c_void, CStr};
use std::sync::Mutex;

/// The first error Embree reported since the last [`Device::check`].
#[derive(Default)]
struct ErrorSlot {
    message: Mutex<Option<String>>,
}

/// An owned `RTCDevice` and its error slot. Released on drop (Embree keeps it alive
/// internally while scenes created from it still exist).
pub struct Device {
    handle: sys::RTCDevice,
    // Boxed so that the address given to Embree as the callback's user pointer is stable.
    errors: Box<ErrorSlot>,
}

// SAFETY: an RTCDevice may be used from any thread (Embree's API is thread safe for
// distinct scenes, and for queries on committed scenes); the error slot is a Mutex.
unsafe impl Send for Device {}
// SAFETY: see `Send`; shared references only read the handle or lock the mutex.
unsafe impl Sync for Device {}

/// Embree's error callback: records the first message in the device's slot.
unsafe extern "C" fn record_error(user: *mut c_void, code: sys::RTCError, text: *const c_char) {
    if user.is_null() {
        return;
    }
    // SAFETY: `user` is the `ErrorSlot` boxed inside the `Device` that registered
    // this callback; the device outlives every call Embree makes on it.
    let slot = unsafe { &*(user as *const ErrorSlot) };
    let message = if text.is_null() {
        String::new()
    } else {
        // SAFETY: Embree passes a NUL-terminated string valid for this call.
        unsafe { CStr::from_ptr(text) }
            .to_string_lossy()
            .into_owned()
    };
    if let Ok(mut guard) = slot.message.lock() {
        guard.get_or_insert_with(|| format!("Embree error {}: {message}", error_name(code)));
    }
}

/// The name of an Embree error code; any other value (the callback receives
/// whatever integer the library passes, so `RTCError` is a newtype, not an enum)
/// is shown as a number.
pub fn error_name(code: sys::RTCError) -> String {
    let name = match code {
        sys::RTCError::RTC_ERROR_NONE => "RTC_ERROR_NONE",
        sys::RTCError::RTC_ERROR_UNKNOWN => "RTC_ERROR_UNKNOWN",
        sys::RTCError::RTC_ERROR_INVALID_ARGUMENT => "RTC_ERROR_INVALID_ARGUMENT",
        sys::RTCError::RTC_ERROR_INVALID_OPERATION => "RTC_ERROR_INVALID_OPERATION",
        sys::RTCError::RTC_ERROR_OUT_OF_MEMORY => "RTC_ERROR_OUT_OF_MEMORY",
        sys::RTCError::RTC_ERROR_UNSUPPORTED_CPU => "RTC_ERROR_UNSUPPORTED_CPU",
        sys::RTCError::RTC_ERROR_CANCELLED => "RTC_ERROR_CANCELLED",
        other => return format!("code {}", other.0),
    };
    name.to_string()
}

impl Device {
    /// Create a device (`config` as in `rtcNewDevice`, e.g. `""` or `"threads=1"`).
    pub fn new(config: &str) -> Result<Device> {
        let config = std::ffi::CString::new(config)
            .map_err(|_| Error::runtime("Embree device configuration contains a NUL byte"))?;
        // SAFETY: `config` is a valid NUL-terminated string for the duration of the call.
        let handle = unsafe { sys::rtcNewDevice(config.as_ptr()) };
        if handle.is_null() {
            // SAFETY: a null device is allowed here: it returns the thread-local error.
            let code = unsafe { sys::rtcGetDeviceError(std::ptr::null_mut()) };
            return Err(Error::runtime(format!(
                "could not create an Embree device ({}); is libembree3 installed and does this CPU support SSE2?",
                error_name(code)
            )));
        }
        let errors = Box::new(ErrorSlot::default());
        // SAFETY: `handle` is a live device; the user pointer is the boxed slot whose
        // address is stable and which lives as long as the device (see Drop).
        unsafe {
            sys::rtcSetDeviceErrorFunction(
                handle,
                Some(record_error),
                &*errors as *const ErrorSlot as *mut c_void,
            )
        };
        Ok(Device { handle, errors })
    }

    /// The raw handle, for the scene code in this module.
    pub(super) fn handle(&self) -> sys::RTCDevice {
        self.handle
    }

    /// `Err(Error::Runtime)` naming `what` if Embree reported an error since the last check.
    pub fn check(&self, what: &str) -> Result<()> {
        let recorded = self
            .errors
            .message
            .lock()
            .map(|mut guard| guard.take())
            .unwrap_or_else(|_| Some("Embree error slot poisoned".into()));
        match recorded {
            Some(message) => Err(Error::runtime(format!("{what}: {message}"))),
            None => Ok(()),
        }
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: we own one reference to the device; the error callback is removed
        // first so that Embree never calls into a freed slot.
        unsafe {
            sys::rtcSetDeviceErrorFunction(self.handle, None, std::ptr::null_mut());
            sys::rtcReleaseDevice(self.handle);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_error_code_embree_passes_is_recorded_by_name_or_number() {
        let slot = ErrorSlot::default();
        let user = &slot as *const ErrorSlot as *mut c_void;
        let text = c"bad thing";
        for (code, shown) in [
            (
                sys::RTCError::RTC_ERROR_INVALID_ARGUMENT,
                "RTC_ERROR_INVALID_ARGUMENT",
            ),
            (sys::RTCError(0xDEAD_BEEF), "code 3735928559"),
        ] {
            // SAFETY: `user` is a live ErrorSlot and `text` a NUL-terminated string,
            // as Embree passes them.
            unsafe { record_error(user, code, text.as_ptr()) };
            let message = slot.message.lock().unwrap().take().unwrap();
            assert_eq!(message, format!("Embree error {shown}: bad thing"));
        }
    }
}
