//! Hostile input: values outside their type, content poured into
//! messages, data that is not a regular file, compressed files holding more
//! than they say.

use super::*;

#[test]
fn ascii_nrrd_samples_must_be_values_of_the_type() {
    let dir = tempfile::tempdir().unwrap();
    for (ty, bad) in [
        ("uchar", "nan"),
        ("uchar", "1e400"),
        ("uchar", "-5"),
        ("uchar", "256"),
        ("uchar", "3.5"),
        ("short", "40000"),
        ("ushort", "inf"),
        ("float", "1e400"),
        ("float", "nan"),
    ] {
        let mut text = nrrd_header(ty, [2, 2, 2], "encoding: ascii\n\n");
        text.push_str(&format!("1 2 3 {bad} 5 6 7 8\n"));
        let p = write(dir.path(), "a.nrrd", text.as_bytes());
        let e = open_volume(&p, None).unwrap_err();
        assert_format_error(e, "a.nrrd", &[bad, "is not a valid"]);
    }
    // In range, integral: read.
    let text = nrrd_header("uchar", [2, 2, 2], "encoding: ascii\n\n") + "0 1 2 3 4 5 6 255.0\n";
    let p = write(dir.path(), "ok.nrrd", text.as_bytes());
    assert_eq!(open_volume(&p, None).unwrap().data[7], 255.0);
}

#[test]
fn error_messages_quote_file_content_briefly() {
    let dir = tempfile::tempdir().unwrap();
    let secret = "HOME=/root\u{1b}[2J".repeat(200);
    let text = nrrd_header("uchar", [2, 2, 2], "encoding: ascii\n\n") + &secret;
    let p = write(dir.path(), "env.nrrd", text.as_bytes());
    let m = message(&open_volume(&p, None).unwrap_err());
    assert!(m.contains("is not a number"), "{m}");
    assert!(m.len() < 300, "{} characters: {m}", m.len());
    assert!(
        !m.contains('\u{1b}'),
        "control characters are escaped: {m:?}"
    );
    assert!(m.contains('…'), "{m}");
}

#[cfg(unix)]
#[test]
fn detached_data_must_be_a_regular_file() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.raw");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    let mut targets = vec![("/dev/zero".to_string(), "/dev/zero")];
    if made.map(|s| s.success()).unwrap_or(false) {
        targets.push(("pipe.raw".to_string(), "pipe.raw"));
    }
    targets.push((".".to_string(), "."));
    for (name, needle) in targets {
        let header = nrrd_header(
            "uchar",
            [2, 2, 2],
            &format!("encoding: raw\ndata file: {name}\n"),
        );
        let p = write(dir.path(), "d.nhdr", header.as_bytes());
        // Both the whole-file and the streaming reader refuse, without blocking.
        let e = open_volume(&p, None).unwrap_err();
        let m = message(&e);
        assert!(
            m.contains(needle) && m.contains("not a regular file"),
            "{m}"
        );
        match tetralod::store::streaming::FileSlices::open(&p) {
            Err(e) => assert!(message(&e).contains("not a regular file"), "{e}"),
            Ok(_) => panic!("{name}: the streaming reader opened it"),
        }
    }
}

#[test]
fn detached_data_outside_the_header_folder_needs_data_anywhere() {
    use tetralod::store::streaming::FileSlices;
    let root = tempfile::tempdir().unwrap();
    let (hdr_dir, other) = (root.path().join("h"), root.path().join("other"));
    std::fs::create_dir_all(hdr_dir.join("sub")).unwrap();
    std::fs::create_dir_all(&other).unwrap();
    let samples = [1u8, 2, 3, 4, 5, 6, 7, 8];
    write(&other, "d.raw", &samples);
    write(&hdr_dir.join("sub"), "d.raw", &samples);
    let link = hdr_dir.join("link.raw");
    std::os::unix::fs::symlink(other.join("d.raw"), &link).unwrap();
    let absolute = other.join("d.raw").display().to_string();
    let anywhere = tetralod::ArraySelection {
        data_anywhere: true,
        ..Default::default()
    };
    let want: Vec<f32> = samples.iter().map(|&v| v as f32).collect();
    for (name, inside) in [
        ("sub/d.raw", true),
        ("../other/d.raw", false),
        (absolute.as_str(), false),
        ("link.raw", false),
    ] {
        let header = nrrd_header(
            "uchar",
            [2, 2, 2],
            &format!("encoding: raw\ndata file: {name}\n"),
        );
        let p = write(&hdr_dir, "d.nhdr", header.as_bytes());
        let whole = open_volume(&p, None);
        let streamed = FileSlices::open(&p);
        if inside {
            assert_eq!(whole.unwrap().data, want);
            assert!(streamed.unwrap().is_some());
        } else {
            for e in [whole.unwrap_err(), streamed.err().unwrap()] {
                let m = message(&e);
                assert!(
                    m.contains("d.nhdr") && m.contains("outside the header's folder"),
                    "{m}"
                );
                assert!(m.contains("--data-anywhere"), "{m}");
            }
        }
        // Allowed, every one reads the same samples.
        assert_eq!(
            tetralod::open_volume_with(&p, None, &anywhere)
                .unwrap()
                .data,
            want,
            "{name}"
        );
        assert!(FileSlices::open_with(&p, &anywhere, 1 << 20)
            .unwrap()
            .is_some());
    }
}

#[test]
fn a_header_longer_than_the_limit_is_refused_as_such() {
    let dir = tempfile::tempdir().unwrap();
    // 17 MiB of comments before the fields: whole and streamed, the reader
    // says the header is too long (not that a field is missing).
    let mut text = String::from("NRRD0004\n");
    let comment = format!("# {}\n", "x".repeat(1000));
    while text.len() < (17 << 20) {
        text.push_str(&comment);
    }
    text.push_str("type: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n");
    let mut bytes = text.into_bytes();
    bytes.extend_from_slice(&[7u8; 8]);
    let p = write(dir.path(), "long.nrrd", &bytes);
    let m = message(&open_volume(&p, None).unwrap_err());
    assert!(
        m.contains("longer than 16 MiB") && m.contains("long.nrrd"),
        "{m}"
    );
    match tetralod::store::streaming::FileSlices::open(&p) {
        Err(e) => assert!(message(&e).contains("longer than 16 MiB"), "{e}"),
        Ok(_) => panic!("the streaming reader opened it"),
    }
    // Just under the limit is read.
    let mut text = String::from("NRRD0004\n");
    while text.len() + comment.len() < (16 << 20) - 100 {
        text.push_str(&comment);
    }
    text.push_str("type: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n");
    let mut bytes = text.into_bytes();
    bytes.extend_from_slice(&[7u8; 8]);
    let p = write(dir.path(), "fits.nrrd", &bytes);
    assert_eq!(open_volume(&p, None).unwrap().data, vec![7.0; 8]);
    assert!(tetralod::store::streaming::FileSlices::open(&p)
        .unwrap()
        .is_some());
}

#[test]
fn a_gzip_nifti_is_inflated_no_further_than_its_header_says() {
    let dir = tempfile::tempdir().unwrap();
    let n = Nifti::new([4, 3, 2], 2, 8);
    // 24 voxels, then a megabyte the header does not account for.
    let mut voxels = vec![7u8; 24];
    voxels.extend(std::iter::repeat_n(0u8, 1 << 20));
    let p = write(dir.path(), "bomb.nii.gz", &gzip(&n.bytes(&voxels)));
    let m = message(&open_volume(&p, None).unwrap_err());
    assert!(
        m.contains("1 bytes too many"),
        "read past the header's size: {m}"
    );
}
