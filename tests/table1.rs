//! The paper's Table 1 on the real MRI template.

use tetralod::input::open_volume;
use tetralod::wavelet::reconstruct::table1;
use tetralod::{EncodedVolume, SampleType};
use tetralod_tests::data_path;

#[test]
fn mni_template_improves_at_every_ratio() {
    let volume = open_volume(&data_path("mni152_t1_2009a_1mm.nii.gz"), None).unwrap();
    assert_eq!(volume.sample_type, SampleType::U8);
    let encoded = EncodedVolume::encode(&volume, Some(5)).unwrap();
    let rows = table1(&volume, &encoded);
    assert_eq!(
        rows.iter().map(|r| r.ratio_log2).collect::<Vec<_>>(),
        vec![3, 6, 9, 12, 15]
    );
    for r in &rows {
        assert!(r.rms_with > 0.0 && r.rms_with < r.rms_without, "{r:?}");
        assert!(r.improvement > 0.0 && r.improvement < 1.0, "{r:?}");
    }
    // Errors grow with the downsampling ratio.
    for w in rows.windows(2) {
        assert!(w[1].rms_without > w[0].rms_without && w[1].rms_with > w[0].rms_with);
    }
    eprintln!("{rows:#?}");
}
