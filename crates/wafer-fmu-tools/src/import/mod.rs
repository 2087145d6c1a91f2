//! Other FMUs, as a master sees them: [`description`] reads any FMU's
//! `modelDescription.xml` (FMI 2.0 or 3.0: variables, causality, units, binaries); [`host`]
//! loads an FMI 2.0 Co-Simulation binary and calls it through the C API, [`host3`] an FMI
//! 3.0 one; [`any`] picks the host from the archive's FMI version; [`unpack`] unpacks an
//! archive within limits.

pub mod any;
pub mod description;
pub mod host;
pub mod host3;
pub mod unpack;

use host::HostError;
use std::collections::VecDeque;
use std::fmt::Write;
use std::os::raw::c_int;

/// The standard's status categories an FMU declares
/// ([`description::STATUS_LOG_CATEGORIES`]), as the C strings of its `SetDebugLogging`.
pub(crate) struct StatusCategories {
    names: Vec<std::ffi::CString>,
    pointers: Vec<*const std::os::raw::c_char>,
}

impl StatusCategories {
    pub(crate) fn of(d: &description::Description) -> Self {
        let names: Vec<std::ffi::CString> =
            d.status_log_categories().iter().filter_map(|n| std::ffi::CString::new(*n).ok()).collect();
        let pointers = names.iter().map(|n| n.as_ptr()).collect();
        StatusCategories { names, pointers }
    }

    /// Their number and the array of pointers, valid while `self` is; none when the FMU
    /// declares none.
    pub(crate) fn pointers(&self) -> Option<(usize, *const *const std::os::raw::c_char)> {
        debug_assert_eq!(self.names.len(), self.pointers.len());
        (!self.pointers.is_empty()).then(|| (self.pointers.len(), self.pointers.as_ptr()))
    }
}

/// What an FMU instance logged, as `[status:category] text` lines: the last [`Log::KEPT`]
/// of them. Once it is full a new line takes the buffer of the oldest, so that an FMU that
/// logs at every call (with logging on, as the master runs any `--plant`) costs no
/// allocation and no memory growth over a long run, and an error quotes what the FMU said
/// last.
#[derive(Debug, Default)]
pub struct Log {
    lines: VecDeque<String>,
    /// The lines no longer kept.
    dropped: u64,
}

impl Log {
    /// The lines kept.
    pub const KEPT: usize = 64;

    /// One line from the FMU's logger callback.
    pub fn push(&mut self, status: c_int, category: &str, text: &str) {
        let mut line = if self.lines.len() == Self::KEPT {
            self.dropped += 1;
            self.lines.pop_front().unwrap_or_default()
        } else {
            String::new()
        };
        line.clear();
        let _ = write!(line, "[{status}:{category}] {text}");
        self.lines.push_back(line);
    }

    /// The lines kept, oldest first.
    pub fn to_vec(&self) -> Vec<String> {
        self.lines.iter().cloned().collect()
    }

    /// The lines kept, joined by "; ", after the number of earlier ones no longer kept.
    pub fn joined(&self) -> String {
        let kept = self.lines.iter().map(String::as_str).collect::<Vec<_>>().join("; ");
        match self.dropped {
            0 => kept,
            n => format!("({n} earlier messages not kept) {kept}"),
        }
    }
}

/// The check of every host call: `Ok(status)` for OK (0) and Warning (1), otherwise an
/// error with the model, the call, the status by its name in `names` (the standard's
/// statuses in order; an integer outside them is named as such) and what the FMU logged.
/// A status is read as a plain integer because a foreign binary may return any value.
pub(crate) fn check_status(
    model: &str,
    call: &str,
    status: c_int,
    names: &[&str],
    log: &Log,
) -> Result<c_int, HostError> {
    if status == 0 || status == 1 {
        return Ok(status);
    }
    let name = usize::try_from(status).ok().and_then(|i| names.get(i)).map_or_else(
        || format!("{status} (not a status; expected 0 to {})", names.len() - 1),
        |n| n.to_string(),
    );
    Err(HostError(format!("{model}: {call} returned {name}: {}", log.joined())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_status_is_named_or_reported_as_an_integer_with_the_messages() {
        let names = ["fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal"];
        let mut log = Log::default();
        log.push(3, "logStatusError", "bad value");
        assert_eq!(check_status("M", "fmi3DoStep", 0, &names, &log), Ok(0));
        assert_eq!(check_status("M", "fmi3DoStep", 1, &names, &log), Ok(1));
        assert_eq!(
            check_status("M", "fmi3DoStep", 3, &names, &log).unwrap_err().0,
            "M: fmi3DoStep returned fmi3Error: [3:logStatusError] bad value"
        );
        for odd in [7, -1] {
            assert_eq!(
                check_status("M", "fmi3DoStep", odd, &names, &Log::default()).unwrap_err().0,
                format!("M: fmi3DoStep returned {odd} (not a status; expected 0 to 4): ")
            );
        }
    }

    #[test]
    fn the_log_keeps_its_last_lines_and_reuses_their_buffers() {
        let mut log = Log::default();
        for i in 0..Log::KEPT {
            log.push(0, "logCalls", &format!("call {i:03}"));
        }
        assert_eq!(log.joined().matches("; ").count(), Log::KEPT - 1);
        let buffers: Vec<*const u8> = log.lines.iter().map(|l| l.as_ptr()).collect();
        for i in Log::KEPT..3 * Log::KEPT + 5 {
            log.push(0, "logCalls", &format!("call {i:03}"));
        }
        let lines = log.to_vec();
        assert_eq!(lines.len(), Log::KEPT);
        assert_eq!(lines[0], format!("[0:logCalls] call {:03}", 2 * Log::KEPT + 5));
        assert_eq!(lines[Log::KEPT - 1], format!("[0:logCalls] call {:03}", 3 * Log::KEPT + 4));
        assert!(log
            .joined()
            .starts_with(&format!("({} earlier messages not kept) [0:logCalls]", 2 * Log::KEPT + 5)));
        // Every line since the log was full was written into a buffer it already had.
        let mut now: Vec<*const u8> = log.lines.iter().map(|l| l.as_ptr()).collect();
        let mut before = buffers;
        now.sort();
        before.sort();
        assert_eq!(now, before);
    }
}
