//! A byte stream produced a block at a time (a decompressed block, a
//! decoded run of base64, a converted run of samples, an assembled row):
//! the blocks' sources implement [`Blocks`], and [`Staged`] hands their
//! bytes out as one [`Read`].

use std::io::Read;

/// A source of bytes produced a block at a time.
pub(crate) trait Blocks {
    /// Puts the next block's bytes in `block` (given empty); `Ok(false)` at
    /// the end of the stream.
    fn next_block(&mut self, block: &mut Vec<u8>) -> std::io::Result<bool>;
}

/// The bytes of a [`Blocks`] source as one stream.
pub(crate) struct Staged<S> {
    source: S,
    /// The current block, handed out from `at`.
    block: Vec<u8>,
    at: usize,
}

impl<S: Blocks> Staged<S> {
    pub(crate) fn new(source: S) -> Self {
        Staged {
            source,
            block: Vec::new(),
            at: 0,
        }
    }
}

impl<S: Blocks> Read for Staged<S> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        while self.at == self.block.len() {
            self.block.clear();
            self.at = 0;
            if !self.source.next_block(&mut self.block)? {
                return Ok(0);
            }
        }
        let k = out.len().min(self.block.len() - self.at);
        out[..k].copy_from_slice(&self.block[self.at..self.at + k]);
        self.at += k;
        Ok(k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Blocks of 0, 1, …, n − 1 bytes (the empty one skipped), each byte its
    /// block's length.
    struct Counting(usize, usize);

    impl Blocks for Counting {
        fn next_block(&mut self, block: &mut Vec<u8>) -> std::io::Result<bool> {
            if self.0 == self.1 {
                return Ok(false);
            }
            block.extend(std::iter::repeat_n(self.0 as u8, self.0));
            self.0 += 1;
            Ok(true)
        }
    }

    /// Read in pieces of every size, the stream is the blocks in order.
    #[test]
    fn the_stream_is_the_blocks_in_order() {
        let want: Vec<u8> = (0..8u8)
            .flat_map(|n| std::iter::repeat_n(n, n as usize))
            .collect();
        for piece in 1..10 {
            let mut s = Staged::new(Counting(0, 8));
            let mut got = Vec::new();
            let mut buf = vec![0u8; piece];
            loop {
                let n = s.read(&mut buf).unwrap();
                if n == 0 {
                    break;
                }
                got.extend_from_slice(&buf[..n]);
            }
            assert_eq!(got, want, "pieces of {piece}");
        }
    }
}
