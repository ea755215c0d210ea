//! The parts of H.264 (ITU-T H.264, §7.3.2.1) the MP4 reader needs before handing the
//! stream to the decoder: a sequence parameter set's profile, chroma format, bit depth,
//! coded size (after cropping) and whether its luma is full range (VUI
//! `video_full_range_flag`; absent = video range 16–235), and the conversion of MP4's
//! length-prefixed NAL units to the start-code form (Annex B) decoders take.

/// What a sequence parameter set says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SequenceParameters {
    /// `profile_idc` (66 baseline, 77 main, 100 high, 110 high 10, …).
    pub profile: u8,
    /// 0 monochrome, 1 4:2:0, 2 4:2:2, 3 4:4:4.
    pub chroma_format: u32,
    /// Bits per luma sample.
    pub bit_depth: u32,
    /// Displayed width and height (px), cropping applied.
    pub width: u32,
    /// Displayed height (px).
    pub height: u32,
    /// Luma spans 0–255 rather than 16–235.
    pub full_range: bool,
}

/// Reads bits most significant first from an RBSP (emulation prevention removed).
struct Bits<'a> {
    data: &'a [u8],
    at: usize,
}

impl Bits<'_> {
    fn bit(&mut self) -> Option<u32> {
        let byte = *self.data.get(self.at / 8)?;
        let b = (byte >> (7 - self.at % 8)) & 1;
        self.at += 1;
        Some(u32::from(b))
    }

    fn bits(&mut self, n: u32) -> Option<u32> {
        (0..n).try_fold(0u32, |v, _| Some((v << 1) | self.bit()?))
    }

    /// Unsigned exp-Golomb code ue(v).
    fn ue(&mut self) -> Option<u32> {
        let mut zeros = 0;
        while self.bit()? == 0 {
            zeros += 1;
            if zeros > 31 {
                return None;
            }
        }
        Some(((1u64 << zeros) - 1 + u64::from(self.bits(zeros)?)).min(u64::from(u32::MAX)) as u32)
    }

    /// Signed exp-Golomb code se(v).
    fn se(&mut self) -> Option<i64> {
        let k = i64::from(self.ue()?);
        Some(if k % 2 == 1 { (k + 1) / 2 } else { -(k / 2) })
    }
}

/// The RBSP of a NAL unit: its header byte dropped and every emulation-prevention
/// byte (0x03 after two zero bytes) removed.
fn rbsp(nal: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(nal.len());
    let mut zeros = 0;
    for &b in nal.iter().skip(1) {
        if zeros >= 2 && b == 3 {
            zeros = 0;
            continue;
        }
        zeros = if b == 0 { zeros + 1 } else { 0 };
        out.push(b);
    }
    out
}

fn skip_scaling_list(bits: &mut Bits<'_>, size: usize) -> Option<()> {
    let (mut last, mut next) = (8i64, 8i64);
    for _ in 0..size {
        if next != 0 {
            next = (last + bits.se()? + 256) % 256;
        }
        if next != 0 {
            last = next;
        }
    }
    Some(())
}

/// Parses a sequence parameter set NAL unit (header byte included); None when it is
/// cut short or not an SPS.
pub fn parse_sps(nal: &[u8]) -> Option<SequenceParameters> {
    if nal.first()? & 0x1F != 7 {
        return None;
    }
    let data = rbsp(nal);
    let mut b = Bits { data: &data, at: 0 };
    let profile = b.bits(8)? as u8;
    b.bits(16)?; // constraint flags, level
    b.ue()?; // seq_parameter_set_id
    let (mut chroma_format, mut bit_depth) = (1, 8);
    if matches!(
        profile,
        100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135
    ) {
        chroma_format = b.ue()?;
        if chroma_format == 3 {
            b.bit()?; // separate_colour_plane_flag
        }
        bit_depth = b.ue()?.checked_add(8)?;
        b.ue()?; // bit_depth_chroma_minus8
        b.bit()?; // qpprime_y_zero_transform_bypass_flag
        if b.bit()? == 1 {
            let lists = if chroma_format == 3 { 12 } else { 8 };
            for i in 0..lists {
                if b.bit()? == 1 {
                    skip_scaling_list(&mut b, if i < 6 { 16 } else { 64 })?;
                }
            }
        }
    }
    b.ue()?; // log2_max_frame_num_minus4
    match b.ue()? {
        0 => {
            b.ue()?; // log2_max_pic_order_cnt_lsb_minus4
        }
        1 => {
            b.bit()?;
            b.se()?;
            b.se()?;
            for _ in 0..b.ue()?.min(255) {
                b.se()?;
            }
        }
        _ => {}
    }
    b.ue()?; // max_num_ref_frames
    b.bit()?; // gaps_in_frame_num_value_allowed_flag
    let width_mbs = u64::from(b.ue()?) + 1;
    let height_units = u64::from(b.ue()?) + 1;
    let frame_mbs_only = b.bit()?;
    if frame_mbs_only == 0 {
        b.bit()?; // mb_adaptive_frame_field_flag
    }
    b.bit()?; // direct_8x8_inference_flag
    let mut crop = [0u64; 4];
    if b.bit()? == 1 {
        for c in &mut crop {
            *c = u64::from(b.ue()?);
        }
    }
    let (sub_w, sub_h) = match chroma_format {
        1 => (2, 2),
        2 => (2, 1),
        _ => (1, 1),
    };
    let crop_unit_y = sub_h * (2 - u64::from(frame_mbs_only));
    let width = (width_mbs * 16).checked_sub(sub_w * (crop[0] + crop[1]))?;
    let height = (height_units * 16 * (2 - u64::from(frame_mbs_only)))
        .checked_sub(crop_unit_y * (crop[2] + crop[3]))?;
    let mut full_range = false;
    if b.bit()? == 1 {
        if b.bit()? == 1 && b.bits(8)? == 255 {
            b.bits(32)?; // sar_width, sar_height
        }
        if b.bit()? == 1 {
            b.bit()?; // overscan_appropriate_flag
        }
        if b.bit()? == 1 {
            b.bits(3)?; // video_format
            full_range = b.bit()? == 1;
        }
    }
    Some(SequenceParameters {
        profile,
        chroma_format,
        bit_depth,
        width: u32::try_from(width).ok()?,
        height: u32::try_from(height).ok()?,
        full_range,
    })
}

/// Appends the NAL units of an MP4 sample (each prefixed by its big-endian length of
/// `length_size` bytes) to `out` in start-code form; Err(offset in the sample) where a
/// length runs past the sample's end.
pub fn length_prefixed_to_annex_b(
    sample: &[u8],
    length_size: usize,
    out: &mut Vec<u8>,
) -> Result<(), usize> {
    let mut at = 0;
    while at < sample.len() {
        let len_bytes = sample.get(at..at + length_size).ok_or(at)?;
        let len = len_bytes
            .iter()
            .fold(0usize, |v, &b| (v << 8) | usize::from(b));
        let nal = sample
            .get(at + length_size..at + length_size + len)
            .ok_or(at)?;
        out.extend_from_slice(&[0, 0, 0, 1]);
        out.extend_from_slice(nal);
        at += length_size + len;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_golomb_codes_decode() {
        // 1 → 0, 010 → 1, 011 → 2, 00100 → 3; se: 010 → +1, 011 → −1.
        let data = [0b1010_0110, 0b0100_0100, 0b1100_0000];
        let mut b = Bits { data: &data, at: 0 };
        assert_eq!(
            [b.ue(), b.ue(), b.ue(), b.ue()],
            [Some(0), Some(1), Some(2), Some(3)]
        );
        assert_eq!([b.se(), b.se()], [Some(1), Some(-1)]);
    }

    #[test]
    fn emulation_prevention_bytes_are_removed() {
        assert_eq!(rbsp(&[0x67, 0, 0, 3, 1, 0, 0, 3]), [0, 0, 1, 0, 0]);
    }

    #[test]
    fn length_prefixed_units_become_start_codes_and_a_short_one_is_named() {
        let mut out = Vec::new();
        length_prefixed_to_annex_b(&[0, 2, 0xAA, 0xBB, 0, 1, 0xCC], 2, &mut out).unwrap();
        assert_eq!(out, [0, 0, 0, 1, 0xAA, 0xBB, 0, 0, 0, 1, 0xCC]);
        assert_eq!(
            length_prefixed_to_annex_b(&[0, 1, 0xAA, 0, 5, 1], 2, &mut out),
            Err(3)
        );
    }
}
