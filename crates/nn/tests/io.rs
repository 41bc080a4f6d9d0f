//! Safetensors round trip, atomic writes, and corrupt or truncated files as errors.

use std::path::PathBuf;

use se_nn::io::{load_safetensors, save_safetensors, write_atomic};
use se_nn::NnError;

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("se-nn-io-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sample_tensors() -> Vec<(String, Vec<usize>, Vec<f32>)> {
    vec![
        (
            "actor.layers.0.weight".into(),
            vec![2, 3],
            vec![1.0, -2.5, 3.25, f32::MIN_POSITIVE, -0.0, 1e30],
        ),
        ("actor.layers.0.bias".into(), vec![2], vec![0.5, -0.5]),
        ("scalar".into(), vec![1], vec![42.0]),
        // Empty tensors occur (e.g. Adam state of a categorical head's absent log_std).
        ("empty.m".into(), vec![0], vec![]),
    ]
}

#[test]
fn round_trip_is_bit_exact_and_leaves_no_temporary() {
    let dir = scratch_dir("roundtrip");
    let path = dir.join("model.safetensors");
    let tensors = sample_tensors();
    save_safetensors(&path, &tensors).unwrap();
    // Overwriting works too (rename over an existing file).
    save_safetensors(&path, &tensors).unwrap();
    let map = load_safetensors(&path).unwrap();
    assert_eq!(map.len(), tensors.len());
    for (name, shape, data) in &tensors {
        let (s, d) = &map[name];
        assert_eq!(s, shape);
        assert!(
            d.iter().zip(data).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{name}"
        );
    }
    let entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(entries, vec![std::ffi::OsString::from("model.safetensors")]);

    write_atomic(&dir.join("meta.json"), b"{\"ok\":true}").unwrap();
    assert_eq!(
        std::fs::read(dir.join("meta.json")).unwrap(),
        b"{\"ok\":true}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_inputs_to_save_are_errors() {
    let dir = scratch_dir("badsave");
    let path = dir.join("x.safetensors");
    let wrong_len = vec![("w".to_string(), vec![2, 2], vec![1.0; 3])];
    assert!(matches!(
        save_safetensors(&path, &wrong_len),
        Err(NnError::Format { .. })
    ));
    let duplicate = vec![
        ("w".to_string(), vec![1], vec![1.0]),
        ("w".to_string(), vec![1], vec![2.0]),
    ];
    assert!(matches!(
        save_safetensors(&path, &duplicate),
        Err(NnError::Format { .. })
    ));
    let no_dir = dir.join("missing").join("x.safetensors");
    assert!(matches!(
        save_safetensors(&no_dir, &sample_tensors()),
        Err(NnError::Io { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn corrupt_and_truncated_files_are_errors_naming_the_path() {
    let dir = scratch_dir("corrupt");
    let good = dir.join("good.safetensors");
    save_safetensors(&good, &sample_tensors()).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let bad = dir.join("bad.safetensors");

    // Every truncation is an error, never a panic.
    for cut in 0..bytes.len() {
        std::fs::write(&bad, &bytes[..cut]).unwrap();
        let err = load_safetensors(&bad).unwrap_err();
        assert!(matches!(err, NnError::Format { .. }), "cut {cut}: {err}");
        assert!(err.to_string().contains("bad.safetensors"), "{err}");
    }
    // Garbage, a header length pointing past the end, and a corrupted header.
    std::fs::write(&bad, b"this is not a safetensors file at all").unwrap();
    assert!(load_safetensors(&bad).is_err());
    let mut huge = bytes.clone();
    huge[..8].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
    std::fs::write(&bad, &huge).unwrap();
    assert!(load_safetensors(&bad).is_err());
    let mut flipped = bytes.clone();
    for b in flipped[8..40].iter_mut() {
        *b = b'}';
    }
    std::fs::write(&bad, &flipped).unwrap();
    assert!(load_safetensors(&bad).is_err());

    // A valid file of another dtype is rejected with the tensor's name.
    let header = br#"{"h":{"dtype":"F16","shape":[2],"data_offsets":[0,4]}}"#;
    let mut f16 = (header.len() as u64).to_le_bytes().to_vec();
    f16.extend_from_slice(header);
    f16.extend_from_slice(&[0, 60, 0, 60]);
    std::fs::write(&bad, &f16).unwrap();
    let err = load_safetensors(&bad).unwrap_err();
    assert!(
        err.to_string().contains("`h`") && err.to_string().contains("F16"),
        "{err}"
    );

    let err = load_safetensors(&dir.join("absent.safetensors")).unwrap_err();
    assert!(matches!(err, NnError::Io { .. }) && err.to_string().contains("absent.safetensors"));
    let _ = std::fs::remove_dir_all(&dir);
}
