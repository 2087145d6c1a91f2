//! Other FMUs, as a master sees them: [`description`] reads any FMU's
//! `modelDescription.xml` (FMI 2.0 or 3.0: variables, causality, units, binaries); [`host`]
//! loads an FMI 2.0 Co-Simulation binary and calls it through the C API, [`host3`] an FMI
//! 3.0 one; [`any`] picks the host from the archive's FMI version.

pub mod any;
pub mod description;
pub mod host;
pub mod host3;

use host::HostError;
use std::os::raw::c_int;

/// The check of every host call: `Ok(status)` for OK (0) and Warning (1), otherwise an
/// error with the model, the call, the status by its name in `names` (the standard's
/// statuses in order; an integer outside them is named as such) and what the FMU logged.
/// A status is read as a plain integer because a foreign binary may return any value.
pub(crate) fn check_status(
    model: &str,
    call: &str,
    status: c_int,
    names: &[&str],
    messages: &[String],
) -> Result<c_int, HostError> {
    if status == 0 || status == 1 {
        return Ok(status);
    }
    let name = usize::try_from(status).ok().and_then(|i| names.get(i)).map_or_else(
        || format!("{status} (not a status; expected 0 to {})", names.len() - 1),
        |n| n.to_string(),
    );
    Err(HostError(format!("{model}: {call} returned {name}: {}", messages.join("; "))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_status_is_named_or_reported_as_an_integer_with_the_messages() {
        let names = ["fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal"];
        let log = vec!["[error] bad value".to_string()];
        assert_eq!(check_status("M", "fmi3DoStep", 0, &names, &log), Ok(0));
        assert_eq!(check_status("M", "fmi3DoStep", 1, &names, &log), Ok(1));
        assert_eq!(
            check_status("M", "fmi3DoStep", 3, &names, &log).unwrap_err().0,
            "M: fmi3DoStep returned fmi3Error: [error] bad value"
        );
        for odd in [7, -1] {
            assert_eq!(
                check_status("M", "fmi3DoStep", odd, &names, &[]).unwrap_err().0,
                format!("M: fmi3DoStep returned {odd} (not a status; expected 0 to 4): ")
            );
        }
    }
}
