//! The FMU library's metadata ([`wafer_fmu::description`], re-exported here) written out:
//! [`xml`] the FMI 2.0 `modelDescription.xml`, [`xml3`] the FMI 3.0 one, [`html`] the
//! `documentation/index.html` of each archive.

pub mod html;
pub mod xml;
pub mod xml3;

pub use wafer_fmu::description::*;
