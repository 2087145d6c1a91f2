//! Unpacking an FMU that came from outside. An archive is data: before anything is written,
//! every entry's name must stay inside the folder it is unpacked into (no `..` out of it:
//! "zip slip"; an absolute name is taken relative to the folder), and the sizes its central directory declares must stay within
//! [`Limits`], per entry and in total, so that a small archive cannot expand into a full disk
//! (a 1 MB archive of a 1 GiB resource of zeros; at a ratio of 1,000, 100 MB would become
//! 100 GB, on every worker of a study). While unpacking, each entry is read to its declared
//! size and no further: one that holds more is refused as forged.
//!
//! The limits are [`Limits::DEFAULT`] (1 GiB in all, 256 MiB per entry), raised or lowered by
//! `WAFER_FMU_MAX_UNPACKED=TOTAL[,ENTRY]` in the environment (bytes, or with a suffix K, M, G
//! for powers of 1024) or by the command line's `--max-unpacked` ([`set_limits`]).

use std::io::{Read, Seek};
use std::path::Path;
use std::sync::RwLock;

/// The most an archive may unpack to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// All entries together [bytes].
    pub total: u64,
    /// One entry [bytes].
    pub entry: u64,
}

impl Limits {
    /// 1 GiB in all, 256 MiB per entry: far above an FMU's binaries and tables, far below a
    /// disk.
    pub const DEFAULT: Limits = Limits { total: 1 << 30, entry: 256 << 20 };

    /// The environment variable that sets the limits.
    pub const VARIABLE: &'static str = "WAFER_FMU_MAX_UNPACKED";

    /// `TOTAL` or `TOTAL,ENTRY` (each in bytes, or with a suffix K, M or G: powers of 1024);
    /// `ENTRY` defaults to the smaller of `TOTAL` and the default's.
    pub fn parse(text: &str) -> Result<Limits, String> {
        let size = |s: &str| -> Result<u64, String> {
            let s = s.trim();
            let (digits, unit) = match s.char_indices().last() {
                Some((i, c)) if c.is_ascii_alphabetic() => (&s[..i], c.to_ascii_uppercase()),
                _ => (s, 'B'),
            };
            let shift = match unit {
                'B' => 0,
                'K' => 10,
                'M' => 20,
                'G' => 30,
                _ => {
                    return Err(format!("{s:?}: expected a number of bytes, or one with a suffix K, M or G"))
                }
            };
            let n: u64 = digits
                .trim()
                .parse()
                .map_err(|_| format!("{s:?}: expected a number of bytes, or one with a suffix K, M or G"))?;
            n.checked_mul(1 << shift)
                .filter(|&n| n > 0)
                .ok_or_else(|| format!("{s:?}: expected a size above 0 and below 16 EiB"))
        };
        let mut parts = text.split(',');
        let total = size(parts.next().unwrap_or(""))?;
        let entry = match parts.next() {
            Some(e) => size(e)?,
            None => total.min(Limits::DEFAULT.entry),
        };
        if parts.next().is_some() {
            return Err(format!("{text:?}: expected TOTAL or TOTAL,ENTRY"));
        }
        Ok(Limits { total, entry })
    }
}

static SET: RwLock<Option<Limits>> = RwLock::new(None);

/// The limits of this process from now on (the command line's `--max-unpacked`), over the
/// environment's.
pub fn set_limits(limits: Limits) {
    *SET.write().unwrap_or_else(|e| e.into_inner()) = Some(limits);
}

/// The limits in force: [`set_limits`]'s, else `WAFER_FMU_MAX_UNPACKED`'s, else the default.
pub fn limits() -> Result<Limits, String> {
    if let Some(l) = *SET.read().unwrap_or_else(|e| e.into_inner()) {
        return Ok(l);
    }
    match std::env::var(Limits::VARIABLE) {
        Ok(v) => Limits::parse(&v).map_err(|e| format!("{}={v}: {e}", Limits::VARIABLE)),
        Err(_) => Ok(Limits::DEFAULT),
    }
}

/// Sizes as people read them.
fn bytes(n: u64) -> String {
    match n {
        n if n >= 1 << 30 => format!("{:.1} GiB ({n} bytes)", n as f64 / (1u64 << 30) as f64),
        n if n >= 1 << 20 => format!("{:.1} MiB ({n} bytes)", n as f64 / (1u64 << 20) as f64),
        n => format!("{n} bytes"),
    }
}

/// Refuses an archive whose entries would leave the folder or exceed `limits`, from its
/// central directory, before anything is unpacked.
pub fn check<R: Read + Seek>(
    zip: &mut zip::ZipArchive<R>,
    archive: &Path,
    limits: Limits,
) -> Result<(), String> {
    let raise = format!("set {}=TOTAL[,ENTRY] or --max-unpacked to raise the limits", Limits::VARIABLE);
    let mut total: u64 = 0;
    for i in 0..zip.len() {
        let e =
            zip.by_index_raw(i).map_err(|e| format!("{}: unreadable entry {i}: {e}", archive.display()))?;
        let name = e
            .name()
            .map(|n| n.into_owned())
            .unwrap_or_else(|_| String::from_utf8_lossy(e.name_raw()).into_owned());
        if e.enclosed_name().is_none() {
            return Err(format!(
                "{}: entry {name:?} would be written outside the folder it is unpacked into; nothing was unpacked",
                archive.display()
            ));
        }
        if e.size() > limits.entry {
            return Err(format!(
                "{}: entry {name:?} unpacks to {}, above the limit of {} per entry ({} in the archive); \
                 nothing was unpacked ({raise})",
                archive.display(),
                bytes(e.size()),
                bytes(limits.entry),
                bytes(e.compressed_size())
            ));
        }
        total = total.saturating_add(e.size());
    }
    if total > limits.total {
        return Err(format!(
            "{}: its {} entries unpack to {}, above the limit of {} in all; nothing was unpacked ({raise})",
            archive.display(),
            zip.len(),
            bytes(total),
            bytes(limits.total)
        ));
    }
    Ok(())
}

/// Unpacks `archive` into `dir` after [`check`], each entry read to its declared size only.
pub fn unzip(archive: &Path, dir: &Path, limits: Limits) -> Result<(), String> {
    let file = std::fs::File::open(archive).map_err(|e| format!("cannot open {}: {e}", archive.display()))?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| format!("{} is not a zip archive: {e}", archive.display()))?;
    check(&mut zip, archive, limits)?;
    let failed = |e: &dyn std::fmt::Display| format!("cannot unpack {}: {e}", archive.display());
    for i in 0..zip.len() {
        let mut e = zip.by_index(i).map_err(|e| failed(&e))?;
        let Some(relative) = e.enclosed_name() else { return Err(failed(&"an entry outside the folder")) };
        let path = dir.join(relative);
        if e.is_dir() {
            std::fs::create_dir_all(&path).map_err(|e| failed(&e))?;
            continue;
        }
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| failed(&e))?;
        }
        let declared = e.size();
        let name = e
            .name()
            .map(|n| n.into_owned())
            .unwrap_or_else(|_| String::from_utf8_lossy(e.name_raw()).into_owned());
        let mut out = std::fs::File::create(&path).map_err(|e| failed(&e))?;
        let n = std::io::copy(&mut (&mut e).take(declared + 1), &mut out).map_err(|e| failed(&e))?;
        if n > declared {
            drop(out);
            let _ = std::fs::remove_file(&path);
            return Err(format!(
                "{}: entry {name:?} holds more than the {} its header declares: a damaged or forged archive",
                archive.display(),
                bytes(declared)
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn archive(dir: &Path, entries: &[(&str, usize)]) -> std::path::PathBuf {
        let path = dir.join("a.fmu");
        let mut z = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
        let opts =
            zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        for (name, size) in entries {
            z.start_file(*name, opts).unwrap();
            let chunk = vec![0u8; 1 << 16];
            let mut left = *size;
            while left > 0 {
                let n = left.min(chunk.len());
                z.write_all(&chunk[..n]).unwrap();
                left -= n;
            }
        }
        z.finish().unwrap();
        path
    }

    #[test]
    fn limits_parse_as_written() {
        assert_eq!(Limits::parse("2G").unwrap(), Limits { total: 2 << 30, entry: 256 << 20 });
        assert_eq!(Limits::parse("64M,8M").unwrap(), Limits { total: 64 << 20, entry: 8 << 20 });
        assert_eq!(Limits::parse("1000").unwrap(), Limits { total: 1000, entry: 1000 });
        for bad in ["", "0", "12T", "-5", "1G,2G,3G", "lots"] {
            assert!(Limits::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn an_archive_that_unpacks_beyond_a_limit_is_refused_before_anything_is_written() {
        let tmp = tempfile::tempdir().unwrap();
        // 40 MiB of zeros: a few tens of kB in the archive.
        let a = archive(tmp.path(), &[("modelDescription.xml", 100), ("resources/zeros.bin", 40 << 20)]);
        assert!(std::fs::metadata(&a).unwrap().len() < 1 << 20);
        let out = tmp.path().join("out");
        std::fs::create_dir(&out).unwrap();
        let e = unzip(&a, &out, Limits { total: 1 << 30, entry: 16 << 20 }).unwrap_err();
        assert!(e.contains("entry \"resources/zeros.bin\" unpacks to 40.0 MiB (41943040 bytes), above the limit of 16.0 MiB"), "{e}");
        assert!(e.contains(Limits::VARIABLE), "{e}");
        let e = unzip(&a, &out, Limits { total: 32 << 20, entry: 64 << 20 }).unwrap_err();
        assert!(
            e.contains("its 2 entries unpack to 40.0 MiB (41943140 bytes), above the limit of 32.0 MiB"),
            "{e}"
        );
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0, "nothing written");
        unzip(&a, &out, Limits { total: 64 << 20, entry: 64 << 20 }).unwrap();
        assert_eq!(std::fs::metadata(out.join("resources/zeros.bin")).unwrap().len(), 40 << 20);
    }

    #[test]
    fn an_entry_that_would_leave_the_folder_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        for (placeholder, name) in [("xx/evil.so", "../evil.so"), ("xetc/evil", "/etc/evil")] {
            // Written under a placeholder of the same length, renamed in the bytes (a writer
            // may clean names; the headers' names are not under the CRC).
            let a = archive(tmp.path(), &[("modelDescription.xml", 10), (placeholder, 10)]);
            let bytes = std::fs::read(&a).unwrap();
            let mut forged = Vec::with_capacity(bytes.len());
            let mut i = 0;
            while i < bytes.len() {
                if bytes[i..].starts_with(placeholder.as_bytes()) {
                    forged.extend_from_slice(name.as_bytes());
                    i += name.len();
                } else {
                    forged.push(bytes[i]);
                    i += 1;
                }
            }
            std::fs::write(&a, forged).unwrap();
            let out = tmp.path().join(placeholder.replace('/', "_"));
            std::fs::create_dir(&out).unwrap();
            let r = unzip(&a, &out, Limits::DEFAULT);
            if name.starts_with("..") {
                let e = r.unwrap_err();
                assert!(e.contains("entry \"../evil.so\" would be written outside the folder"), "{e}");
                assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0, "nothing written");
                assert!(!tmp.path().join("evil.so").exists());
            } else {
                // An absolute name is taken inside the folder.
                r.unwrap();
                assert!(out.join("etc/evil").is_file());
            }
        }
    }
}
