//! Flight path JSON, parsed and sampled at a rate from the first byte.
#![no_main]
use tetralod::camera::flight_path::FlightPath;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&fps, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    if let Ok(path) = FlightPath::from_json(text) {
        let _ = path.sample(1.0 + fps as f64, 64, 48);
    }
});
