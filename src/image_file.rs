//! Reading an image file with a clear, one-line error: the one way every
//! command reads operator-supplied images (`ctrvs detect`, labelled folders,
//! `camera.tissue_photo`). A room of its own at the bottom of the layers, so
//! that the simulated camera (`sim`) reads photographs the same way as the
//! detectors (`vision`).
//!
//! `imgcodecs::imread` alone has three problems with bad input: a missing
//! file, a folder or a device all come back as the same empty image; a huge
//! image is either decoded into gigabytes of memory or refused with a raw
//! multi-line OpenCV assertion (its own limit is 2^30 pixels); and a FIFO
//! blocks. [`read_image`] checks that the path is a regular file, reads the
//! pixel size from the file header (PNG, JPEG, BMP, TIFF, WebP) and refuses
//! images above [`MAX_IMAGE_PIXELS`] before anything is decoded, and turns
//! OpenCV's exceptions into one line. Other formats are left to OpenCV's own
//! limit, whose error is wrapped the same way.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use opencv::core::Mat;
use opencv::imgcodecs;
use opencv::prelude::*;

/// Largest image accepted, pixels (10^8, e.g. 10000 x 10000: 300 MB as 8-bit
/// BGR, and the detectors make a few working copies). Endoscope frames are
/// well under a megapixel; this only stops files that would exhaust memory.
pub const MAX_IMAGE_PIXELS: u64 = 100_000_000;

/// Why an image file was refused; `Display` is one line without the path
/// (callers put the path in front, in their own message format).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageFileError {
    #[error("no such file")]
    NotFound,
    #[error("cannot read: {0}")]
    Io(String),
    #[error("not a regular file")]
    NotAFile,
    #[error(
        "image of {width} x {height} pixels is larger than the {MAX_IMAGE_PIXELS} pixels accepted; refused"
    )]
    TooLarge { width: u64, height: u64 },
    #[error("OpenCV could not decode it: {0}")]
    OpenCv(String),
    #[error("not a readable image")]
    NotAnImage,
}

fn io_error(e: &std::io::Error) -> ImageFileError {
    if e.kind() == std::io::ErrorKind::NotFound {
        ImageFileError::NotFound
    } else {
        ImageFileError::Io(e.to_string().to_lowercase())
    }
}

/// Reads an image as stored (`IMREAD_UNCHANGED`: grey, BGR, BGRA, 16-bit),
/// never empty.
pub fn read_image(path: &Path) -> Result<Mat, ImageFileError> {
    read_with(path, imgcodecs::IMREAD_UNCHANGED)
}

/// Reads an image as 8-bit BGR (`IMREAD_COLOR`: OpenCV converts grey,
/// alpha and 16-bit files), never empty: for a photograph used as a picture
/// (the simulated tissue), where the file's own depth does not matter.
pub fn read_colour_image(path: &Path) -> Result<Mat, ImageFileError> {
    read_with(path, imgcodecs::IMREAD_COLOR)
}

/// The checks of [`read_image`], then `imread` with `flags`.
fn read_with(path: &Path, flags: i32) -> Result<Mat, ImageFileError> {
    let meta = std::fs::metadata(path).map_err(|e| io_error(&e))?;
    if !meta.is_file() {
        return Err(ImageFileError::NotAFile);
    }
    let mut file = BufReader::new(File::open(path).map_err(|e| io_error(&e))?);
    if let Some((width, height)) = header_size(&mut file)
        && width.saturating_mul(height) > MAX_IMAGE_PIXELS
    {
        return Err(ImageFileError::TooLarge { width, height });
    }
    drop(file);
    let image =
        imgcodecs::imread(path, flags).map_err(|e| ImageFileError::OpenCv(one_line(&e.message)))?;
    if image.empty() {
        return Err(ImageFileError::NotAnImage);
    }
    Ok(image)
}

/// Text spread over lines (OpenCV's exception messages) joined into one.
pub fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Width and height from the file header, for the formats whose header is
/// simple to read; `None` for anything else or a header that does not parse
/// (OpenCV then decides).
pub fn header_size(r: &mut (impl Read + Seek)) -> Option<(u64, u64)> {
    let mut head = [0u8; 30];
    let n = read_up_to(r, &mut head)?;
    let head = &head[..n];
    if head.starts_with(b"\x89PNG\r\n\x1a\n") {
        png_size(head)
    } else if head.starts_with(&[0xff, 0xd8]) {
        jpeg_size(r)
    } else if head.starts_with(b"BM") {
        bmp_size(head)
    } else if head.starts_with(b"II*\0") || head.starts_with(b"MM\0*") {
        tiff_size(r, head[0] == b'I')
    } else if head.starts_with(b"RIFF") && head.get(8..12) == Some(b"WEBP") {
        webp_size(head)
    } else {
        None
    }
}

/// Fills `buf` as far as the file allows; the number of bytes read.
fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> Option<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]).ok()? {
            0 => break,
            k => n += k,
        }
    }
    Some(n)
}

fn be16(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from(u16::from_be_bytes(
        b.get(at..at + 2)?.try_into().ok()?,
    )))
}

fn be32(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from(u32::from_be_bytes(
        b.get(at..at + 4)?.try_into().ok()?,
    )))
}

fn le16(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from(u16::from_le_bytes(
        b.get(at..at + 2)?.try_into().ok()?,
    )))
}

fn le24(b: &[u8], at: usize) -> Option<u64> {
    let s = b.get(at..at + 3)?;
    Some(u64::from(s[0]) | u64::from(s[1]) << 8 | u64::from(s[2]) << 16)
}

fn le32(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from(u32::from_le_bytes(
        b.get(at..at + 4)?.try_into().ok()?,
    )))
}

/// PNG: the IHDR chunk comes first; width and height at bytes 16 and 20.
fn png_size(head: &[u8]) -> Option<(u64, u64)> {
    (head.get(12..16) == Some(b"IHDR")).then_some(())?;
    Some((be32(head, 16)?, be32(head, 20)?))
}

/// BMP: the info header at byte 14; the old 12-byte core header has 16-bit
/// sizes, the others 32-bit signed (a negative height is a top-down image).
fn bmp_size(head: &[u8]) -> Option<(u64, u64)> {
    if le32(head, 14)? == 12 {
        return Some((le16(head, 18)?, le16(head, 20)?));
    }
    let signed = |at: usize| -> Option<u64> {
        let v = i32::from_le_bytes(head.get(at..at + 4)?.try_into().ok()?);
        Some(u64::from(v.unsigned_abs()))
    };
    Some((signed(18)?, signed(22)?))
}

/// WebP: lossy (`VP8 `), lossless (`VP8L`) or extended (`VP8X`) bitstream,
/// each with its own size field right after the chunk header.
fn webp_size(head: &[u8]) -> Option<(u64, u64)> {
    match head.get(12..16)? {
        b"VP8 " => Some((le16(head, 26)? & 0x3fff, le16(head, 28)? & 0x3fff)),
        b"VP8L" => {
            let bits = le32(head, 21)?;
            Some(((bits & 0x3fff) + 1, ((bits >> 14) & 0x3fff) + 1))
        }
        b"VP8X" => Some((le24(head, 24)? + 1, le24(head, 27)? + 1)),
        _ => None,
    }
}

/// JPEG: walks the marker segments to the first start-of-frame (SOF0-SOF15
/// except DHT, JPG and DAC), which holds height then width.
fn jpeg_size(r: &mut (impl Read + Seek)) -> Option<(u64, u64)> {
    r.seek(SeekFrom::Start(2)).ok()?;
    let mut byte = [0u8; 1];
    loop {
        // A marker is 0xff (possibly repeated as fill) and a code.
        r.read_exact(&mut byte).ok()?;
        if byte[0] != 0xff {
            return None;
        }
        while byte[0] == 0xff {
            r.read_exact(&mut byte).ok()?;
        }
        let code = byte[0];
        if code == 0x01 || (0xd0..=0xd7).contains(&code) {
            continue; // standalone markers carry no length
        }
        if code == 0xd9 || code == 0xda {
            return None; // end of image or scan data before any frame header
        }
        let mut len = [0u8; 2];
        r.read_exact(&mut len).ok()?;
        let len = u16::from_be_bytes(len);
        let is_sof = (0xc0..=0xcf).contains(&code) && ![0xc4, 0xc8, 0xcc].contains(&code);
        if is_sof {
            let mut sof = [0u8; 5];
            r.read_exact(&mut sof).ok()?;
            return Some((be16(&sof, 3)?, be16(&sof, 1)?));
        }
        r.seek(SeekFrom::Current(i64::from(len) - 2)).ok()?;
    }
}

/// Reads an unsigned field of a header at a byte offset.
type FieldReader = fn(&[u8], usize) -> Option<u64>;

/// TIFF: the first image file directory's ImageWidth (256) and ImageLength
/// (257) tags, SHORT or LONG. (BigTIFF is left to OpenCV.)
fn tiff_size(r: &mut (impl Read + Seek), little: bool) -> Option<(u64, u64)> {
    let (u16_at, u32_at): (FieldReader, FieldReader) =
        if little { (le16, le32) } else { (be16, be32) };
    let mut head = [0u8; 8];
    r.seek(SeekFrom::Start(0)).ok()?;
    r.read_exact(&mut head).ok()?;
    r.seek(SeekFrom::Start(u32_at(&head, 4)?)).ok()?;
    let mut count = [0u8; 2];
    r.read_exact(&mut count).ok()?;
    let (mut width, mut height) = (None, None);
    for _ in 0..u16_at(&count, 0)? {
        let mut e = [0u8; 12];
        r.read_exact(&mut e).ok()?;
        let value = match u16_at(&e, 2)? {
            3 => u16_at(&e, 8)?,
            4 => u32_at(&e, 8)?,
            _ => continue,
        };
        match u16_at(&e, 0)? {
            256 => width = Some(value),
            257 => height = Some(value),
            _ => {}
        }
        if let (Some(w), Some(h)) = (width, height) {
            return Some((w, h));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{CV_8UC3, Scalar, Vector};
    use std::io::Cursor;

    /// A real small image of `w` x `h` encoded as `ext` by OpenCV.
    fn encoded(ext: &str, w: i32, h: i32) -> Vec<u8> {
        let m = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(90.0)).expect("mat");
        let mut buf = Vector::<u8>::new();
        assert!(imgcodecs::imencode(ext, &m, &mut buf, &Vector::new()).expect("encode"));
        buf.to_vec()
    }

    #[test]
    fn header_sizes_match_what_opencv_encodes() {
        for ext in [".png", ".jpg", ".bmp", ".tiff", ".webp"] {
            let bytes = encoded(ext, 37, 21);
            assert_eq!(
                header_size(&mut Cursor::new(bytes)),
                Some((37, 21)),
                "{ext}"
            );
        }
    }

    #[test]
    fn unknown_or_truncated_headers_give_no_size() {
        for bytes in [
            &b""[..],
            b"hello",
            b"\x89PNG\r\n\x1a\n",
            &[0xff, 0xd8, 0xff],
        ] {
            assert_eq!(header_size(&mut Cursor::new(bytes)), None, "{bytes:?}");
        }
    }

    #[test]
    fn refuses_missing_files_devices_and_folders_by_name() {
        let dir = tempfile::tempdir().expect("tmp");
        assert_eq!(
            read_image(&dir.path().join("gone.png")).err(),
            Some(ImageFileError::NotFound)
        );
        assert_eq!(
            read_image(Path::new("/dev/null")).err(),
            Some(ImageFileError::NotAFile)
        );
        assert_eq!(read_image(dir.path()).err(), Some(ImageFileError::NotAFile));
    }
}
