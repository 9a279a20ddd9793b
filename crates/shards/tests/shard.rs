//! Parquet round trips of episode records.

use rpf_shards::shard::{self, EpisodeRecord, ShardReader, WriteOptions, meta_keys};

fn record(i: u64, j: usize, t: usize) -> EpisodeRecord {
    let (h, w) = (4u16, 6u16);
    let img = usize::from(h) * usize::from(w) * 3;
    let byte = |k: usize| ((k as u64 * 31 + i * 7) % 251) as u8;
    EpisodeRecord {
        episode: i,
        scene_id: format!("train-{i:04}"),
        scene_hash: format!("{:064x}", i + 1),
        task: if i.is_multiple_of(2) {
            "follow".into()
        } else {
            "home".into()
        },
        seed: 1000 + i,
        noise: 0.2,
        demo_r: 0.5,
        exec_r: 0.1 * i as f32,
        bucket: (i % 3) as u8,
        height: h,
        width: w,
        ref_actions: (0..j).map(|k| (k % 4) as u8).collect(),
        ref_poses: (0..j).map(|k| [k as f32 * 0.4, -(k as f32), 0.5]).collect(),
        ref_images: (0..j * img).map(byte).collect(),
        path_actions: (0..j).map(|k| ((k + 1) % 4) as u8).collect(),
        path_poses: (0..j).map(|k| [k as f32, 1.0, -0.5]).collect(),
        homing: !i.is_multiple_of(2),
        walk_start: [1.0, 2.0, 3.0],
        start_world: [4.25, 5.5, -1.0],
        goal_world: [7.0, 8.125, 0.0],
        obs_images: (0..t * img).map(|k| byte(k + 5)).collect(),
        actions: (0..t).map(|k| (k % 4) as u8).collect(),
        good: (0..t).map(|k| (k % 16) as u8).collect(),
        poses: (0..=t).map(|k| [k as f32, 0.25, 0.125]).collect(),
        collisions: (0..t).map(|k| k % 5 == 0).collect(),
    }
}

#[test]
fn every_column_reads_back() {
    let rows: Vec<EpisodeRecord> = (0..37)
        .map(|i| record(i, 3 + (i as usize % 4), 5 + (i as usize % 3)))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.parquet");
    let opts = WriteOptions {
        row_group_episodes: 8,
        metadata: vec![(meta_keys::KEY.into(), "abc".into())],
        ..WriteOptions::default()
    };
    let bytes = shard::encode(&rows, &opts, &path).unwrap();
    assert_eq!(
        bytes,
        shard::encode(&rows, &opts, &path).unwrap(),
        "encoding is deterministic"
    );
    std::fs::write(&path, &bytes).unwrap();
    let reader = ShardReader::open(&path).unwrap();
    assert_eq!(reader.rows, 37);
    assert_eq!(reader.meta(meta_keys::KEY), Some("abc"));
    assert_eq!(reader.meta(meta_keys::SCHEMA), Some("1"));
    let mut groups = 0;
    let mut back = Vec::new();
    for g in reader {
        let g = g.unwrap();
        assert!(g.len() <= 8);
        groups += 1;
        back.extend(g);
    }
    assert_eq!(
        groups, 5,
        "row groups of 8 episodes are streamed one at a time"
    );
    assert_eq!(back, rows);
}

#[test]
fn inconsistent_records_are_refused() {
    let mut r = record(0, 3, 4);
    r.good.pop();
    let e = shard::encode(&[r], &WriteOptions::default(), std::path::Path::new("x")).unwrap_err();
    assert!(
        e.to_string().contains("good has length 3, expected 4"),
        "{e}"
    );
}

#[test]
fn corrupt_files_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.parquet");
    std::fs::write(&path, b"PAR1 this is not parquet").unwrap();
    let e = ShardReader::open(&path).unwrap_err().to_string();
    assert!(e.contains("bad shard") && e.contains("bad.parquet"), "{e}");
}
