//! What both ABIs share: panics caught at the boundary, C strings read, slices made from the
//! host's pointers, and the `file:` URI of an FMI 2.0 resource location.

use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use crate::error::FmuError;

/// Run `f`, turning a panic into [`FmuError::Panic`].
pub fn guarded<T>(f: impl FnOnce() -> Result<T, FmuError>) -> Result<T, FmuError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".into());
            Err(FmuError::Panic(msg))
        }
    }
}

/// The host's C string `p` (`what` names it in the error).
///
/// # Safety
/// `p` is null or points to a NUL-terminated string that lives for the call.
pub unsafe fn c_str<'a>(p: *const c_char, what: &str) -> Result<&'a str, FmuError> {
    if p.is_null() {
        return Err(FmuError::Argument(format!("{what} is a null pointer")));
    }
    // SAFETY: not null; the caller promises a NUL-terminated string.
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|_| FmuError::Argument(format!("{what} is not UTF-8")))
}

/// The host's array `p` of `n` values (`what` names it in the error).
///
/// # Safety
/// `p` is null or points to `n` values that live for the call.
pub unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], FmuError> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(FmuError::Argument(format!("{what} is a null pointer")));
    }
    // SAFETY: not null; the caller promises n readable values.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// The host's writable array `p` of `n` values.
///
/// # Safety
/// `p` is null or points to `n` writable values that live for the call.
pub unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, what: &str) -> Result<&'a mut [T], FmuError> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(FmuError::Argument(format!("{what} is a null pointer")));
    }
    // SAFETY: not null; the caller promises n writable values.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// The local path of a `file:` URI (`file:///a/b`, `file:/a/b`, `file://localhost/a/b`,
/// percent-encoded bytes decoded).
pub fn file_uri_path(uri: &str) -> Result<PathBuf, FmuError> {
    let bad = || {
        FmuError::Argument(format!(
            "the resource location `{uri}` is not a local file: URI"
        ))
    };
    let rest = uri.strip_prefix("file:").ok_or_else(bad)?;
    let path = if let Some(r) = rest.strip_prefix("//") {
        let slash = r.find('/').ok_or_else(bad)?;
        let host = &r[..slash];
        if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
            return Err(bad());
        }
        &r[slash..]
    } else {
        rest
    };
    if !path.starts_with('/') {
        return Err(bad());
    }
    let bytes = path.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            let hex = std::str::from_utf8(&bytes[i + 1..i + 3]).map_err(|_| bad())?;
            out.push(u8::from_str_radix(hex, 16).map_err(|_| bad())?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    use std::os::unix::ffi::OsStringExt;
    Ok(PathBuf::from(std::ffi::OsString::from_vec(out)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_uris_give_their_paths() {
        for (uri, want) in [
            ("file:///tmp/a%20b/resources/", "/tmp/a b/resources/"),
            ("file:/tmp/x", "/tmp/x"),
            ("file://localhost/tmp/x", "/tmp/x"),
        ] {
            assert_eq!(file_uri_path(uri).expect(uri), PathBuf::from(want));
        }
        for uri in ["http://x/y", "file://elsewhere/tmp", "/tmp/x", "file:rel"] {
            assert!(file_uri_path(uri).is_err(), "{uri}");
        }
    }

    #[test]
    fn a_panic_becomes_an_error() {
        let e = guarded::<()>(|| panic!("boom")).expect_err("caught");
        assert!(e.to_string().contains("boom"), "{e}");
    }
}
