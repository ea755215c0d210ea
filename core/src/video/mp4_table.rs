//! An MP4 track's sample table (ISO/IEC 14496-12 §8.6–8.7) turned into one entry per
//! coded frame: its file offset and size (stsz, stco/co64, stsc), decoding and
//! composition times (stts, ctts) and whether it is a key frame (stss). Written here
//! with every index and sum checked: re_mp4 0.4 parses the boxes safely but indexes
//! the tables it builds from them without checks (a chunk number past the chunk
//! offsets panics), so only its box structs are used.

use re_mp4::StblBox;

/// One coded frame, in decoding order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleEntry {
    /// Byte offset in the file.
    pub offset: u64,
    /// Size (bytes).
    pub size: u64,
    /// A key (sync) frame.
    pub key: bool,
    /// Decoding time (track time units).
    pub decode_time: i64,
    /// Composition (presentation) time (track time units).
    pub composition_time: i64,
    /// Duration (track time units).
    pub duration: u64,
}

/// The frames of a sample table whose data must lie within `file_size` bytes; Err says
/// what is inconsistent.
pub fn samples(stbl: &StblBox, file_size: u64) -> Result<Vec<SampleEntry>, String> {
    let stsz = &stbl.stsz;
    let count = if stsz.sample_size == 0 {
        stsz.sample_sizes.len() as u64
    } else {
        u64::from(stsz.sample_count)
    };
    if stsz.sample_size > 0 && count > file_size / u64::from(stsz.sample_size) {
        return Err(format!(
            "{count} samples of {} bytes inside the file ({file_size} bytes)",
            stsz.sample_size
        ));
    }
    let count = count as usize;
    let size_of = |k: usize| -> u64 {
        if stsz.sample_size == 0 {
            u64::from(stsz.sample_sizes[k])
        } else {
            u64::from(stsz.sample_size)
        }
    };
    let chunks: Vec<u64> = match (&stbl.stco, &stbl.co64) {
        (Some(stco), _) => stco.entries.iter().map(|&o| u64::from(o)).collect(),
        (None, Some(co64)) => co64.entries.clone(),
        (None, None) => return Err("a chunk offset table (stco or co64)".into()),
    };
    let mut out = Vec::with_capacity(count);
    let runs = &stbl.stsc.entries;
    for (r, run) in runs.iter().enumerate() {
        let first = run.first_chunk as usize;
        let next = runs
            .get(r + 1)
            .map_or(chunks.len() + 1, |n| n.first_chunk as usize);
        if first == 0 || next <= first && r + 1 < runs.len() {
            return Err(format!(
                "sample-to-chunk runs with increasing first chunks from 1, found {first} then {next}"
            ));
        }
        for chunk in first..next.min(chunks.len() + 1) {
            let mut at = chunks[chunk - 1];
            for _ in 0..run.samples_per_chunk {
                if out.len() == count {
                    break;
                }
                let size = size_of(out.len());
                let end = at
                    .checked_add(size)
                    .filter(|&e| e <= file_size)
                    .ok_or_else(|| {
                        format!(
                            "sample {} ({size} bytes at {at}) inside the file ({file_size} bytes)",
                            out.len()
                        )
                    })?;
                out.push(SampleEntry {
                    offset: at,
                    size,
                    key: stbl.stss.is_none(),
                    decode_time: 0,
                    composition_time: 0,
                    duration: 0,
                });
                at = end;
            }
        }
    }
    if out.len() != count {
        return Err(format!(
            "a sample-to-chunk table that places all {count} samples, it places {}",
            out.len()
        ));
    }
    let mut k = 0;
    let mut t: i64 = 0;
    for e in &stbl.stts.entries {
        for _ in 0..e.sample_count {
            let Some(s) = out.get_mut(k) else { break };
            s.decode_time = t;
            s.duration = u64::from(e.sample_delta);
            t = t.saturating_add(i64::from(e.sample_delta));
            k += 1;
        }
    }
    if k != count {
        return Err(format!(
            "decoding times (stts) for all {count} samples, found {k}"
        ));
    }
    let mut k = 0;
    for e in stbl.ctts.iter().flat_map(|c| &c.entries) {
        for _ in 0..e.sample_count {
            let Some(s) = out.get_mut(k) else { break };
            s.composition_time = i64::from(e.sample_offset);
            k += 1;
        }
    }
    for s in &mut out {
        s.composition_time = s.decode_time.saturating_add(s.composition_time);
    }
    for &n in stbl.stss.iter().flat_map(|s| &s.entries) {
        if let Some(s) = (n as usize).checked_sub(1).and_then(|i| out.get_mut(i)) {
            s.key = true;
        }
    }
    Ok(out)
}
