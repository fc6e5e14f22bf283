pub mod bench;
pub mod decode;
pub mod demo;
pub mod encode;
pub mod extract;
pub mod info;
pub mod rms;
pub mod synth;
