//! The stored fuzz corpus of the text readers (`fuzz/replay/<target>/`: seeds from the
//! repository's files and the mutations cargo-fuzz kept for new coverage) replayed
//! through the same readers the fuzz targets drive: none may panic, and the seeds
//! (`seed-*`, files as the commands and the labs write them) are read.

#[path = "../../fuzz/fuzz_targets/text_readers.rs"]
mod text_readers;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

#[test]
fn the_stored_corpus_of_every_text_reader_replays_without_a_panic() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/replay");
    let dir = std::env::temp_dir().join(format!("oscilens-fuzz-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (mut panics, mut unread_seeds) = (Vec::new(), Vec::new());
    for (target, file_name) in text_readers::TEXT_TARGETS {
        let mut inputs: Vec<_> = std::fs::read_dir(root.join(target))
            .unwrap_or_else(|e| panic!("fuzz/replay/{target}: {e}"))
            .map(|e| e.unwrap().path())
            .collect();
        inputs.sort();
        let mut counts = [0usize; 2];
        assert!(
            inputs.len() >= 2,
            "fuzz/replay/{target} holds {} inputs",
            inputs.len()
        );
        for input in &inputs {
            let path = dir.join(file_name);
            std::fs::copy(input, &path).unwrap();
            let replay = catch_unwind(AssertUnwindSafe(|| {
                text_readers::read_text_input(target, &path)
            }));
            let seed = input
                .file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("seed-");
            match replay {
                Err(_) => panics.push(input.display().to_string()),
                Ok(read) if seed && !read => unread_seeds.push(input.display().to_string()),
                Ok(read) => counts[usize::from(read)] += 1,
            }
        }
        println!(
            "{target}: {} inputs, {} read, {} refused",
            inputs.len(),
            counts[1],
            counts[0]
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(panics.is_empty(), "panicked on:\n{}", panics.join("\n"));
    assert!(
        unread_seeds.is_empty(),
        "seeds not read:\n{}",
        unread_seeds.join("\n")
    );
}
