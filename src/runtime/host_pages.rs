//! Zeroed host memory mapped straight from the kernel: page-aligned, and resident only where
//! written, so an array padded far past its data costs the data's pages alone. The CPU device can
//! use such memory as a buffer in place (`Client::upload_pages`).

use super::error::{Result, RuntimeError};

pub struct HostPages {
    ptr: *mut u8,
    len: usize,
}

// SAFETY: the mapping is owned, and shared only as `&[u8]`/`&mut [u8]` under Rust's borrow rules.
unsafe impl Send for HostPages {}
unsafe impl Sync for HostPages {}

impl HostPages {
    /// `len` zero bytes, none of them resident until written.
    pub fn zeroed(len: usize) -> Result<HostPages> {
        if len == 0 {
            return Ok(HostPages {
                ptr: std::ptr::NonNull::dangling().as_ptr(),
                len,
            });
        }
        // SAFETY: an anonymous private mapping of `len` bytes, checked below.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            return Err(RuntimeError::Usage(format!(
                "mapping {:.2} GB of host memory: {}",
                len as f64 / 1e9,
                std::io::Error::last_os_error()
            )));
        }
        Ok(HostPages {
            ptr: ptr as *mut u8,
            len,
        })
    }

    pub fn as_slice(&self) -> &[u8] {
        // SAFETY: `len` mapped bytes, zero or written through `as_mut_slice`.
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }

    pub fn as_mut_slice(&mut self) -> &mut [u8] {
        // SAFETY: as above, borrowed uniquely.
        unsafe { std::slice::from_raw_parts_mut(self.ptr, self.len) }
    }
}

impl Drop for HostPages {
    fn drop(&mut self) {
        if self.len > 0 {
            // SAFETY: the mapping made in `zeroed`, unmapped once.
            unsafe { libc::munmap(self.ptr as *mut libc::c_void, self.len) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Resident pages of the mapping, by the kernel's own count (`mincore`).
    fn resident_pages(pages: &HostPages) -> usize {
        let page = 4096;
        let mut flags = vec![0u8; pages.len.div_ceil(page)];
        // SAFETY: a page-aligned mapping of `len` bytes and one flag byte per page.
        let status = unsafe {
            libc::mincore(
                pages.ptr as *mut libc::c_void,
                pages.len,
                flags.as_mut_ptr(),
            )
        };
        assert_eq!(status, 0);
        flags.iter().filter(|f| *f & 1 == 1).count()
    }

    #[test]
    fn untouched_pages_cost_nothing_and_read_as_zero() {
        let mut pages = HostPages::zeroed(1 << 30).unwrap();
        assert_eq!(pages.as_slice().as_ptr() as usize % 4096, 0);
        pages.as_mut_slice()[12345] = 7;
        assert_eq!(resident_pages(&pages), 1);
        assert_eq!(pages.as_slice()[12345], 7);
        assert_eq!(pages.as_slice()[(1 << 30) - 1], 0);
    }
}
