//! Frames decoded ahead on threads of their own, handed out in order: while one thread
//! tracks frame k, the others decode k + 1, k + 2, …. Each reader thread opens its own
//! reader of the recording ([`FrameSource::reopen`]) and decodes blocks of
//! [`BLOCK_FRAMES`] frames in turn with the others (reader w takes blocks w, w + n, …),
//! so the frames of one block come from one reader in order and no reordering is
//! needed; each reader is at most one block ahead of the consumer (a bounded channel),
//! so memory stays at (readers × (block + 1)) frames whatever the recording's length.
//! Dropping the reader stops the threads after the frame each is decoding.
//!
//! Rayon is not used for this: a reader blocks on its channel while the consumer is
//! behind, which would hold a pool thread that the tracking needs.

use std::ops::Range;
use std::sync::mpsc::{Receiver, sync_channel};
use std::thread::JoinHandle;

use super::source::{FrameError, FrameSource};
use crate::imgproc::GrayImage;

/// Consecutive frames one reader decodes before the next reader's turn.
pub const BLOCK_FRAMES: usize = 4;

/// A frame and its index.
type Decoded = (usize, Result<GrayImage, FrameError>);

/// Frames `range` of a recording, decoded ahead (see the module doc).
pub struct ReadAhead {
    receivers: Vec<Receiver<Decoded>>,
    next: usize,
    range: Range<usize>,
    threads: Vec<JoinHandle<()>>,
}

impl ReadAhead {
    /// Starts `readers` threads (at least 1) over `range` of `source`; None when the
    /// source cannot open another reader of its recording (then read it in place).
    pub fn start(
        source: &dyn FrameSource,
        range: Range<usize>,
        readers: usize,
    ) -> Result<Option<Self>, FrameError> {
        let readers = readers.max(1);
        let mut sources = Vec::with_capacity(readers);
        for _ in 0..readers {
            match source.reopen() {
                Some(reader) => sources.push(reader?),
                None => return Ok(None),
            }
        }
        let mut receivers = Vec::with_capacity(readers);
        let mut threads = Vec::with_capacity(readers);
        for (w, mut reader) in sources.into_iter().enumerate() {
            let (send, receive) = sync_channel::<Decoded>(BLOCK_FRAMES);
            let range = range.clone();
            receivers.push(receive);
            threads.push(std::thread::spawn(move || {
                let first = range.start + w * BLOCK_FRAMES;
                for block in (first..range.end).step_by(readers * BLOCK_FRAMES) {
                    for k in block..(block + BLOCK_FRAMES).min(range.end) {
                        let frame = reader.read(k);
                        let failed = frame.is_err();
                        // A closed channel: the consumer is gone.
                        if send.send((k, frame)).is_err() || failed {
                            return;
                        }
                    }
                }
            }));
        }
        Ok(Some(Self {
            receivers,
            next: range.start,
            range,
            threads,
        }))
    }

    /// The next frame in order, with its index; None after the last.
    pub fn next_frame(&mut self) -> Option<Decoded> {
        if self.next >= self.range.end {
            return None;
        }
        let k = self.next;
        let reader = ((k - self.range.start) / BLOCK_FRAMES) % self.receivers.len();
        self.next += 1;
        Some(
            self.receivers[reader]
                .recv()
                .unwrap_or((k, Err(FrameError::ReaderStopped { index: k }))),
        )
    }
}

impl Drop for ReadAhead {
    fn drop(&mut self) {
        // Closing the channels first lets every reader stop at its next send.
        self.receivers.clear();
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
    }
}

/// The frames of `range`, read ahead on `readers` threads where the source can open
/// more readers, otherwise one after the other from `source` itself: `each` is
/// called with every frame in order; its error stops the reading.
pub fn for_each_frame<E: From<FrameError>>(
    source: &mut dyn FrameSource,
    range: Range<usize>,
    readers: usize,
    mut each: impl FnMut(usize, GrayImage) -> Result<(), E>,
) -> Result<(), E> {
    match ReadAhead::start(source, range.clone(), readers)? {
        Some(mut ahead) => {
            while let Some((k, frame)) = ahead.next_frame() {
                each(k, frame?)?;
            }
        }
        None => {
            for k in range {
                each(k, source.read(k)?)?;
            }
        }
    }
    Ok(())
}

/// Readers to decode ahead with: every core (the consumer mostly waits or works
/// while they decode).
pub fn default_readers() -> usize {
    std::thread::available_parallelism().map_or(2, |n| n.get())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frame k is a 2 × 1 image of value k; frame `bad` (if any) cannot be read.
    #[derive(Clone)]
    struct Counting {
        frames: usize,
        bad: Option<usize>,
    }

    impl FrameSource for Counting {
        fn frames(&self) -> usize {
            self.frames
        }
        fn size(&self) -> (usize, usize) {
            (2, 1)
        }
        fn bit_depth(&self) -> u8 {
            8
        }
        fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
            if Some(index) == self.bad {
                return Err(FrameError::Index { index, frames: 0 });
            }
            Ok(GrayImage::filled(2, 1, index as f32))
        }
        fn reopen(&self) -> Option<Result<Box<dyn FrameSource>, FrameError>> {
            Some(Ok(Box::new(self.clone())))
        }
    }

    #[test]
    fn frames_read_ahead_come_in_order_and_an_error_stops_them() {
        for readers in [1, 2, 3, 5] {
            let mut source = Counting {
                frames: 23,
                bad: None,
            };
            let mut seen = Vec::new();
            for_each_frame::<FrameError>(&mut source, 3..23, readers, |k, img| {
                seen.push((k, img.get(0, 0) as usize));
                Ok(())
            })
            .unwrap();
            assert_eq!(
                seen,
                (3..23).map(|k| (k, k)).collect::<Vec<_>>(),
                "{readers} readers"
            );
        }
        let mut bad = Counting {
            frames: 40,
            bad: Some(17),
        };
        let mut last = 0;
        let e = for_each_frame::<FrameError>(&mut bad, 0..40, 2, |k, _| {
            last = k;
            Ok(())
        });
        assert!(
            matches!(e, Err(FrameError::Index { index: 17, .. })),
            "{e:?}"
        );
        assert_eq!(last, 16);
        // Stopping early (the consumer's error) ends the readers.
        let mut long = Counting {
            frames: 100_000,
            bad: None,
        };
        let stop = for_each_frame::<FrameError>(&mut long, 0..100_000, 2, |k, _| {
            if k == 10 {
                Err(FrameError::ReaderStopped { index: k })
            } else {
                Ok(())
            }
        });
        assert!(matches!(stop, Err(FrameError::ReaderStopped { index: 10 })));
    }
}
