//! Zip archives (`.fmu`, `.ssp`) written whole or not at all.

use crate::{Error, Result};
use std::path::Path;
use zip::write::SimpleFileOptions;

/// The writer `fill` gets from [`write_whole`].
pub type Writer = zip::ZipWriter<std::fs::File>;

/// Deflated entries with a fixed timestamp: identical contents give identical archives.
pub fn options() -> SimpleFileOptions {
    SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default())
}

/// A zip error of the archive being written at `path`.
pub fn zip_error(path: &Path) -> impl Fn(zip::result::ZipError) -> Error + '_ {
    move |e| Error::Package(format!("{}: {e}", path.display()))
}

/// Writes the archive `out` through `fill` (which gets the writer and the temporary
/// file's path, for its messages): into a temporary file beside `out`, renamed over it
/// when complete and removed on any error, so a reader never sees half an archive and a
/// failure leaves nothing behind.
pub fn write_whole(out: &Path, fill: impl FnOnce(&mut Writer, &Path) -> Result<()>) -> Result<()> {
    let extension = out
        .extension()
        .map_or(String::new(), |e| e.to_string_lossy().into_owned());
    let partial = out.with_extension(format!("{extension}.partial-{}", std::process::id()));
    let result = (|| {
        let file = std::fs::File::create(&partial).map_err(|e| Error::io(&partial, e))?;
        let mut zip = zip::ZipWriter::new(file);
        fill(&mut zip, &partial)?;
        zip.finish().map_err(zip_error(&partial))?;
        std::fs::rename(&partial, out).map_err(|e| Error::io(out, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn a_failed_archive_leaves_nothing_and_a_complete_one_replaces_the_old() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a.fmu");
        std::fs::write(&out, b"old").unwrap();
        let failed = write_whole(&out, |zip, _| {
            zip.start_file("x", options()).unwrap();
            zip.write_all(b"half").unwrap();
            Err(Error::Package("no space left".into()))
        });
        assert!(failed.is_err());
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["a.fmu"], "only the old archive remains");
        assert_eq!(std::fs::read(&out).unwrap(), b"old");
        write_whole(&out, |zip, partial| {
            zip.start_file("x", options()).map_err(zip_error(partial))?;
            zip.write_all(b"whole").map_err(|e| Error::io(partial, e))
        })
        .unwrap();
        let mut archive = zip::ZipArchive::new(std::fs::File::open(&out).unwrap()).unwrap();
        let mut text = String::new();
        std::io::Read::read_to_string(&mut archive.by_name("x").unwrap(), &mut text).unwrap();
        assert_eq!(text, "whole");
    }
}
