//! Bad CSV input never panics the importer: it is either rows with strictly increasing time or
//! an error that names the line (property test over CSV-like text).
#![allow(clippy::unwrap_used)]

mod common;

use proptest::prelude::*;
use twin::import::{parse_csv, ImportSpec};

fn spec() -> ImportSpec {
    common::daq_import_spec("time=t,accel_v=a,pzt_v=p,dac_v=d", 0.5, "tap")
}

/// Text from the characters a CSV file is made of, often behind a valid header.
fn csvish() -> impl Strategy<Value = String> {
    let body = proptest::collection::vec(
        prop_oneof![
            Just("0"),
            Just("1"),
            Just("7"),
            Just("."),
            Just("-"),
            Just("e"),
            Just(","),
            Just("\n"),
            Just(" "),
            Just("#"),
            Just("\""),
            Just("x"),
            Just("NaN"),
            Just("inf"),
            Just("1e999"),
            Just("\r\n"),
            Just("t"),
            Just("a"),
        ],
        0..120,
    )
    .prop_map(|v| v.concat());
    (any::<bool>(), body).prop_map(
        |(header, b)| {
            if header {
                format!("t,a,p,d\n{b}")
            } else {
                b
            }
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn csv_like_text_gives_ordered_rows_or_an_error_naming_a_line(text in csvish()) {
        match parse_csv(&text, &spec()) {
            Ok(rows) => {
                prop_assert!(rows.len() >= 3);
                for w in rows.windows(2) {
                    prop_assert!(w[1][0] > w[0][0]);
                }
                for r in &rows {
                    prop_assert!(r.iter().all(|v| v.is_finite()));
                }
            }
            Err(e) => {
                let m = e.to_string();
                prop_assert!(m.contains("line") || m.contains("data rows"), "{}", m);
            }
        }
    }
}

#[test]
fn rows_of_numbers_parse_and_a_bad_cell_names_its_line_and_column() {
    let rows = parse_csv("t,a,p,d\n0,1,0,2\n1,2,4095,4\n2,3,2047.5,6\n", &spec()).unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[2][3], 3.0);
    let e = parse_csv("t,a,p,d\n0,1,0,2\n1,2,inf,4\n2,3,1,6\n", &spec())
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 3") && e.contains("`p`"), "{e}");
}
