//! Messages to the host's logger, with the categories of `fmi2SetDebugLogging` and
//! `fmi3SetDebugLogging`.
//!
//! Errors always reach the logger; warnings, events and call traces only when logging
//! is on for their category. The FMI 2.0 logger is called with the format `"%s"` and the
//! text as its argument, so a '%' in a message cannot be read as a conversion; the FMI 3.0
//! `logMessage` callback takes the message itself.

#![allow(unsafe_code)] // the C boundary: every unsafe block states its SAFETY argument

use super::types::*;
use crate::description::LOG_CATEGORIES;
use crate::fmi3::types::fmi3LogMessageCallback;
use std::ffi::CString;

/// Message categories (the names declared in `LogCategories`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Category {
    Error = 0,
    Warning = 1,
    Events = 2,
    Calls = 3,
}

impl Category {
    fn name(self) -> &'static str {
        LOG_CATEGORIES[self as usize].0
    }

    fn status(self) -> fmi2Status {
        match self {
            Category::Error => fmi2Status::fmi2Error,
            Category::Warning => fmi2Status::fmi2Warning,
            _ => fmi2Status::fmi2OK,
        }
    }
}

/// The host's callback: FMI 2.0's variadic logger or FMI 3.0's logMessage.
#[derive(Debug, Clone, Copy)]
enum Sink {
    Fmi2(fmi2CallbackLogger),
    Fmi3(fmi3LogMessageCallback),
}

/// The host's logger and what it wants to hear.
#[derive(Debug)]
pub struct Logger {
    callback: Sink,
    environment: fmi2ComponentEnvironment,
    instance_name: CString,
    logging_on: bool,
    /// Bit i set: category i enabled.
    enabled: u8,
}

const ALL: u8 = (1 << LOG_CATEGORIES.len()) - 1;

impl Logger {
    pub fn new(
        callback: fmi2CallbackLogger,
        environment: fmi2ComponentEnvironment,
        instance_name: CString,
        logging_on: bool,
    ) -> Self {
        Logger { callback: Sink::Fmi2(callback), environment, instance_name, logging_on, enabled: ALL }
    }

    /// A logger that calls FMI 3.0's `logMessage(instanceEnvironment, status, category,
    /// message)`.
    pub fn new_fmi3(
        callback: fmi3LogMessageCallback,
        environment: fmi2ComponentEnvironment,
        instance_name: CString,
        logging_on: bool,
    ) -> Self {
        Logger { callback: Sink::Fmi3(callback), environment, instance_name, logging_on, enabled: ALL }
    }

    fn has_callback(&self) -> bool {
        match self.callback {
            Sink::Fmi2(cb) => cb.is_some(),
            Sink::Fmi3(cb) => cb.is_some(),
        }
    }

    /// The instance name given at instantiation (copied).
    pub fn instance_name(&self) -> &str {
        self.instance_name.to_str().unwrap_or("?")
    }

    /// `fmi2SetDebugLogging`: `categories` empty means all of them.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> Result<(), String> {
        let mut mask = 0u8;
        for c in categories {
            match LOG_CATEGORIES.iter().position(|(n, _)| n == c) {
                Some(i) => mask |= 1 << i,
                None => {
                    let names: Vec<&str> = LOG_CATEGORIES.iter().map(|(n, _)| *n).collect();
                    return Err(format!("unknown log category {c:?}; expected one of {}", names.join(", ")));
                }
            }
        }
        self.logging_on = on;
        self.enabled = if categories.is_empty() { ALL } else { mask };
        Ok(())
    }

    /// Whether a message of this category would be passed on.
    pub fn wants(&self, category: Category) -> bool {
        self.has_callback()
            && (category == Category::Error || (self.logging_on && self.enabled & (1 << category as u8) != 0))
    }

    /// Passes `message` to the host if it wants this category.
    pub fn log(&self, category: Category, message: &str) {
        self.log_status(category, category.status(), message)
    }

    /// A notice the user must see although the call returns OK (parameters outside a
    /// theorem's conditions): passed with the warning status and category whether or not
    /// logging is on, unless the host turned the warning category off with
    /// `fmi2SetDebugLogging` (`fmi3SetDebugLogging`).
    pub fn notice(&self, message: &str) {
        if self.has_callback() && self.enabled & (1 << Category::Warning as u8) != 0 {
            self.emit(Category::Warning, fmi2Status::fmi2Warning, message);
        }
    }

    /// As [`Logger::log`], with the status passed to the host given explicitly.
    pub fn log_status(&self, category: Category, status: fmi2Status, message: &str) {
        if self.wants(category) {
            self.emit(category, status, message);
        }
    }

    fn emit(&self, category: Category, status: fmi2Status, message: &str) {
        let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
        let cat = CString::new(category.name()).unwrap_or_default();
        match self.callback {
            Sink::Fmi2(Some(cb)) => {
                // SAFETY: the host gave us this callback for this purpose; every pointer
                // passed is a valid NUL-terminated string that outlives the call, and the
                // format "%s" takes exactly the one string argument supplied.
                unsafe {
                    cb(
                        self.environment,
                        self.instance_name.as_ptr(),
                        status as std::os::raw::c_int,
                        cat.as_ptr(),
                        c"%s".as_ptr(),
                        text.as_ptr(),
                    );
                }
            }
            Sink::Fmi3(Some(cb)) => {
                // SAFETY: as above; fmi3Status has the values of fmi2Status up to fmi3Fatal
                // (fmi2Pending is never logged). FMI 3.0's callback has no instance name:
                // the message carries it.
                let text = CString::new(format!("[{}] {}", self.instance_name(), text.to_string_lossy()))
                    .unwrap_or_default();
                // SAFETY: the host's logMessage callback, called with its own environment and
                // NUL-terminated strings that live until it returns.
                unsafe { cb(self.environment, status as std::os::raw::c_int, cat.as_ptr(), text.as_ptr()) }
            }
            _ => {}
        }
    }
}
