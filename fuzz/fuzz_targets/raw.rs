//! Raw files of dims and type taken from the first bytes: whole and
//! streamed.
#![no_main]
mod common;
use tetralod::input::RawSpec;
use tetralod::SampleType;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let [a, b, c, t, rest @ ..] = data else {
        return;
    };
    let ty = [
        SampleType::U8,
        SampleType::U16,
        SampleType::I16,
        SampleType::F32,
    ][(*t & 3) as usize];
    let spec = RawSpec {
        dims: [*a as usize, *b as usize, *c as usize],
        sample_type: ty,
        big_endian: t & 4 != 0,
        spacing: [1.0; 3],
    };
    let p = common::file(Some("r"), "v.raw", rest);
    if let Ok(v) = tetralod::open_volume(&p, Some(&spec)) {
        assert_eq!(v.data.len(), v.dims.iter().product::<usize>());
    }
});
