//! Writes `.fmu` archives: `modelDescription.xml`, `binaries/<platform>/<id>.<ext>`,
//! `resources/start_values.toml` and the extra files (`documentation/index.html`).
//!
//! Archives are deterministic: entries in a fixed order, forward slashes and no `./`
//! prefix, a fixed timestamp (1980-01-01) and fixed permissions, so the same inputs give
//! byte-identical files. Each archive is written to a temporary file in the output folder
//! and renamed into place, so a failure never leaves a partial archive behind.

use crate::description::xml::{render, DefaultExperiment};
use crate::description::{xml3, FmiVersion, ModelMeta, Start};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use wafer_fmu::fmi2::resources::{StartValues, START_VALUES_FILE};
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipWriter};

/// One binary to place in the archive.
#[derive(Debug, Clone)]
pub struct Binary {
    /// Platform folder, e.g. `linux64` or `win64` (FMI 2.0), `x86_64-linux` (FMI 3.0).
    pub platform: &'static str,
    /// File extension of the shared library on that platform (`so`, `dll`).
    pub extension: &'static str,
    pub bytes: Vec<u8>,
}

/// Everything that goes into one archive.
#[derive(Debug, Clone)]
pub struct ArchiveSpec<'a> {
    pub model: &'static ModelMeta,
    /// The FMI version of the description (the binaries carry both interfaces).
    pub version: FmiVersion,
    pub overrides: BTreeMap<String, Start>,
    pub experiment: Option<DefaultExperiment>,
    pub binaries: &'a [Binary],
    /// Extra files: (path inside the archive, contents).
    pub extra: Vec<(String, Vec<u8>)>,
}

/// One entry of a deterministic zip archive.
#[derive(Debug, Clone)]
pub struct ZipEntry {
    /// Path inside the archive (forward slashes, no `./`).
    pub path: String,
    pub bytes: Vec<u8>,
    /// Unix permissions.
    pub mode: u32,
    pub method: CompressionMethod,
}

impl ZipEntry {
    /// A deflated file with mode 0644.
    pub fn deflated(path: &str, bytes: Vec<u8>) -> Self {
        ZipEntry { path: path.into(), bytes, mode: 0o644, method: CompressionMethod::Deflated }
    }

    /// A file stored uncompressed (an archive inside an archive) with mode 0644.
    pub fn stored(path: &str, bytes: Vec<u8>) -> Self {
        ZipEntry { path: path.into(), bytes, mode: 0o644, method: CompressionMethod::Stored }
    }
}

/// A zip archive of `entries` in their order, with a fixed timestamp (1980-01-01), so the
/// same entries always give the same bytes.
pub fn zip_entries(entries: Vec<ZipEntry>) -> Result<Vec<u8>, String> {
    let mut zip = ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for e in entries {
        let options = SimpleFileOptions::default()
            .compression_method(e.method)
            .last_modified_time(DateTime::default())
            .unix_permissions(e.mode);
        zip.start_file(e.path.as_str(), options).map_err(|err| format!("zip entry {}: {err}", e.path))?;
        zip.write_all(&e.bytes).map_err(|err| format!("zip entry {}: {err}", e.path))?;
    }
    let cursor = zip.finish().map_err(|e| format!("finishing the archive: {e}"))?;
    Ok(cursor.into_inner())
}

/// The archive's bytes.
pub fn build(spec: &ArchiveSpec) -> Result<Vec<u8>, String> {
    let xml = match spec.version {
        FmiVersion::V2 => render(spec.model, &spec.overrides, spec.experiment),
        FmiVersion::V3 => xml3::render(spec.model, &spec.overrides, spec.experiment),
    };
    let mut entries = vec![ZipEntry::deflated("modelDescription.xml", xml.into_bytes())];
    for b in spec.binaries {
        entries.push(ZipEntry {
            mode: 0o755,
            ..ZipEntry::deflated(
                &format!("binaries/{}/{}.{}", b.platform, spec.model.model_identifier, b.extension),
                b.bytes.clone(),
            )
        });
    }
    entries.push(ZipEntry::deflated(
        &format!("resources/{START_VALUES_FILE}"),
        StartValues::render(spec.model, &spec.overrides).into_bytes(),
    ));
    for (path, bytes) in &spec.extra {
        entries.push(ZipEntry::deflated(path, bytes.clone()));
    }
    zip_entries(entries)
}

/// Mode of written files on Unix: readable by everyone, as a file written under umask 022
/// (a temporary file starts as 0600).
#[cfg(unix)]
const FILE_MODE: u32 = 0o644;

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename; the
/// file ends with mode 0644 on Unix.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let builder = {
        let mut b = tempfile::Builder::new();
        b.prefix(".partial-");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            b.permissions(std::fs::Permissions::from_mode(FILE_MODE));
        }
        b
    };
    let mut tmp = builder.tempfile_in(dir).map_err(|e| format!("cannot write to {}: {e}", dir.display()))?;
    tmp.write_all(bytes).map_err(|e| format!("writing {}: {e}", path.display()))?;
    tmp.as_file().sync_all().map_err(|e| format!("writing {}: {e}", path.display()))?;
    tmp.persist(path).map_err(|e| format!("renaming into {}: {}", path.display(), e.error))?;
    Ok(())
}

/// The path of a model's archive in `out`.
pub fn archive_path(out: &Path, model: &ModelMeta) -> PathBuf {
    out.join(format!("{}.fmu", model.model_identifier))
}
