//! Trajectory writers: CSV/JSON layout and atomic replacement.
use gmpc_runtime::{SimError, Trajectory};

fn sample() -> Trajectory {
    let mut t = Trajectory::new(vec!["tank.h".into(), "odd,name".into()]);
    t.push(0.0, &[1.0, 2.5]);
    t.push(0.5, &[1.25, f64::NAN]);
    t
}

#[test]
fn csv_has_time_first_and_quotes_when_needed() {
    let csv = sample().to_csv();
    assert_eq!(csv, "time,tank.h,\"odd,name\"\n0,1,2.5\n0.5,1.25,NaN\n");
}

#[test]
fn json_is_columnar_and_non_finite_is_null() {
    let v: serde_json::Value = serde_json::from_str(&sample().to_json()).unwrap();
    assert_eq!(v["names"][0], "tank.h");
    assert_eq!(v["time"][1], 0.5);
    assert_eq!(v["values"]["tank.h"][1], 1.25);
    assert!(v["values"]["odd,name"][1].is_null());
}

#[test]
fn files_are_replaced_atomically_and_errors_name_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.csv");
    std::fs::write(&path, "old").unwrap();
    sample().write_csv(&path).unwrap();
    assert!(std::fs::read_to_string(&path).unwrap().starts_with("time,"));
    let json = dir.path().join("out.json");
    sample().write_json(&json).unwrap();
    assert!(
        std::fs::read_to_string(&json)
            .unwrap()
            .contains("\"names\"")
    );
    // Only the two result files: no temporary left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    let missing = dir.path().join("no/such/dir/out.csv");
    match sample().write_csv(&missing) {
        Err(SimError::Io { path, .. }) => assert!(path.contains("no/such/dir")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn select_keeps_the_requested_columns() {
    let s = sample().select(&["odd,name"]).unwrap();
    assert_eq!(s.names(), ["odd,name"]);
    assert_eq!(s.row(0), [2.5]);
    assert!(sample().select(&["nope"]).is_err());
}

/// Values a writer gets wrong when it is careless: signed zero, subnormals, the extremes, the
/// shortest and longest decimal expansions, integers beyond 2^53.
fn awkward() -> Vec<f64> {
    vec![
        0.0,
        -0.0,
        f64::from_bits(1),
        -f64::from_bits(1),
        f64::MIN_POSITIVE,
        f64::MIN_POSITIVE / 3.0,
        2.2250738585072004e-308,
        1e300,
        -1e300,
        f64::MAX,
        f64::MIN,
        f64::EPSILON,
        0.1,
        0.1 + 0.2,
        1.0 / 3.0,
        -2.0 / 3.0,
        1e-7,
        123456.0,
        9007199254740993.0,
        1e21,
        5e-324,
        std::f64::consts::PI * 1e-100,
        -0.000123456789,
    ]
}

/// CSV values parsed back with `str::parse` (what `gmpc plot` and the tests read with).
fn parse_csv(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines();
    let names = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    (names, rows)
}

#[test]
fn awkward_values_read_back_bit_identical_from_csv_and_json() {
    let values = awkward();
    let names: Vec<String> = (0..values.len()).map(|j| format!("v{j}")).collect();
    let mut t = Trajectory::new(names.clone());
    // Each row a rotation, so every value also appears in the time column.
    for k in 0..values.len() {
        let row: Vec<f64> = (0..values.len())
            .map(|j| values[(j + k) % values.len()])
            .collect();
        t.push(values[k], &row);
    }
    let (read_names, rows) = parse_csv(&t.to_csv());
    assert_eq!(read_names[0], "time");
    assert_eq!(read_names[1..], names[..]);
    assert_eq!(rows.len(), values.len());
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row[0].to_bits(), t.times()[k].to_bits(), "time of row {k}");
        for (j, v) in row[1..].iter().enumerate() {
            assert_eq!(v.to_bits(), t.row(k)[j].to_bits(), "row {k} column {j}");
        }
    }
    let json: serde_json::Value = serde_json::from_str(&t.to_json()).unwrap();
    for (j, n) in names.iter().enumerate() {
        for k in 0..t.len() {
            let v = json["values"][n][k].as_f64().unwrap();
            assert_eq!(v.to_bits(), t.row(k)[j].to_bits(), "{n}[{k}] = {v}");
        }
    }
    for k in 0..t.len() {
        assert_eq!(
            json["time"][k].as_f64().unwrap().to_bits(),
            t.times()[k].to_bits()
        );
    }
}

#[test]
fn numbers_are_spelled_shortest_whole_numbers_without_a_fraction_non_finite_as_before() {
    let mut t = Trajectory::new(vec!["x".into()]);
    for v in [
        0.0,
        -0.0,
        1.0,
        -43210.0,
        0.5,
        1e-7,
        1e300,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ] {
        t.push(1.0, &[v]);
    }
    let csv = t.to_csv();
    let column: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(
        column,
        [
            "0", "-0", "1", "-43210", "0.5", "1e-7", "1e+300", "NaN", "inf", "-inf"
        ]
    );
    // Non-finite numbers are not JSON: null, as before.
    let json: serde_json::Value = serde_json::from_str(&t.to_json()).unwrap();
    assert!(json["values"]["x"][7].is_null() && json["values"]["x"][9].is_null());
    assert_eq!(json["values"]["x"][2], 1.0);
}

/// A table large enough to be formatted in many parts on several threads: the text is the
/// rows in order, each value readable back exactly, and a view writes only its columns.
#[test]
fn a_large_table_is_written_whole_and_in_order_and_a_view_writes_its_columns() {
    let width = 37;
    let names: Vec<String> = (0..width).map(|j| format!("c{j}")).collect();
    let mut t = Trajectory::new(names);
    let mut row = vec![0.0; width];
    for k in 0..5000 {
        for (j, v) in row.iter_mut().enumerate() {
            *v = ((k * width + j) as f64).sin() * 10f64.powi((j as i32 % 9) - 4);
        }
        t.push(k as f64 * 0.01, &row);
    }
    let (_, rows) = parse_csv(&t.to_csv());
    assert_eq!(rows.len(), t.len());
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r[0].to_bits(), t.times()[k].to_bits());
        assert!(
            r[1..]
                .iter()
                .zip(t.row(k))
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }
    let view = t.view(&["c30", "c2"]).unwrap();
    assert_eq!(view.names().collect::<Vec<_>>(), ["c30", "c2"]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("view.csv");
    view.write_csv(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let (names, rows) = parse_csv(&text);
    assert_eq!(names, ["time", "c30", "c2"]);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!([r[1], r[2]], [t.row(k)[30], t.row(k)[2]]);
    }
    // The copy and the view write the same text.
    assert_eq!(text, t.select(&["c30", "c2"]).unwrap().to_csv());
    let json_path = dir.path().join("view.json");
    view.write_json(&json_path).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(json["names"], serde_json::json!(["c30", "c2"]));
    assert_eq!(json["time"].as_array().unwrap().len(), t.len());
    assert_eq!(json["values"]["c2"][4999].as_f64(), Some(t.row(4999)[2]));
    assert!(t.view(&["nope"]).is_err());
}

#[test]
fn json_names_are_escaped() {
    let t = {
        let mut t = Trajectory::new(vec!["a\"b\\c\nd\u{1}é".into()]);
        t.push(0.0, &[1.5]);
        t
    };
    let json: serde_json::Value = serde_json::from_str(&t.to_json()).unwrap();
    assert_eq!(json["names"][0], "a\"b\\c\nd\u{1}é");
    assert_eq!(json["values"]["a\"b\\c\nd\u{1}é"][0], 1.5);
}

#[test]
fn an_empty_table_writes_its_header_and_empty_columns() {
    let t = Trajectory::new(vec!["a".into(), "b".into()]);
    assert_eq!(t.to_csv(), "time,a,b\n");
    let json: serde_json::Value = serde_json::from_str(&t.to_json()).unwrap();
    assert_eq!(json["values"]["b"], serde_json::json!([]));
    assert_eq!(json["time"], serde_json::json!([]));
}

#[test]
fn appended_columns_widen_every_row_in_place() {
    let mut t = Trajectory::new(vec!["a".into(), "b".into()]);
    for k in 0..1000 {
        let k = f64::from(k);
        t.push(0.5 * k, &[k, -k]);
    }
    let mut seen = Vec::new();
    t.append_columns(
        vec!["c".into(), "d".into(), "e".into()],
        |k, time, extra| {
            assert!(extra.iter().all(|v| v.is_nan()), "NaN on entry");
            seen.push(k);
            extra[0] = 2.0 * time;
            extra[2] = k as f64 + 0.25;
        },
    );
    assert_eq!(
        seen,
        (0..1000).collect::<Vec<_>>(),
        "rows in increasing order"
    );
    assert_eq!(t.names(), ["a", "b", "c", "d", "e"]);
    for k in 0..1000 {
        let row = t.row(k);
        let kf = k as f64;
        assert_eq!(&row[..3], &[kf, -kf, kf], "row {k}");
        assert!(row[3].is_nan());
        assert_eq!(row[4], kf + 0.25);
    }
    // No new names: the table is unchanged, every row still visited.
    let before = t.to_csv();
    let mut visits = 0;
    t.append_columns(Vec::new(), |_, _, extra| {
        assert!(extra.is_empty());
        visits += 1;
    });
    assert!(t.to_csv() == before && visits == 1000);
    let mut empty = Trajectory::new(vec!["a".into()]);
    empty.append_columns(vec!["b".into()], |_, _, _| panic!("no rows"));
    assert_eq!(empty.to_csv(), "time,a,b\n");
}
