use super::*;

const HEAD: &str = "t_s,u_swing,u_boom,u_arm,u_bucket,q_swing_rad,q_boom_rad,q_arm_rad,q_bucket_rad";

#[test]
fn repeated_headers_and_time_going_back_start_segments_and_extra_columns_are_ignored() {
    let text = format!(
        "extra,{HEAD}\n1,0,0,0,0,0,0,0,0,0\n1,0.05,0.1,0,0,0,0,0,0,0\n1,0.1,0.1,0,0,0,0.01,0,0,0\n\
         extra,{HEAD}\n1,0,0,0,0,0,0,0,0,0\n1,0.05,0,0,0,0,0,0,0,0\n1,0,0,0,0,0,0,0,0,0\n1,0.05,0,0,0,0,0,0,0,0\n"
    );
    let log = Log::parse("l.csv", &text).unwrap();
    assert_eq!(log.segments.iter().map(Segment::len).collect::<Vec<_>>(), [3, 2, 2]);
    assert_eq!(log.dt_s, 0.05);
    assert_eq!(log.segments[0].u[1], [0.1, 0.0, 0.0, 0.0]);
    assert!(!log.has_tip());
    let round = Log::parse("again.csv", &log.to_csv()).unwrap();
    assert_eq!(round, log);
}

/// A CRLF file's lines are counted as an LF one's; angles in degrees and a tip 1e300 m
/// away are refused naming the line.
#[test]
fn crlf_lines_degrees_and_a_far_tip_are_named() {
    let err = |text: &str| Log::parse("l.csv", text).unwrap_err().to_string();
    let crlf = format!("{HEAD}\r\n0,0,0,0,0,0,0,0,0\r\n0.05,0,0,0,0,0,x,0,0\r\n");
    assert!(err(&crlf).contains("line 3: column q_boom_rad: `x`"), "{}", err(&crlf));
    let deg = format!("{HEAD}\n0,0,0,0,0,0,0,0,0\n0.05,0,0,0,0,0,35.1,-90,0\n");
    assert!(err(&deg).contains("line 3: column q_boom_rad: 35.1 is beyond ±6.283 rad (angles in degrees?"));
    let twice = format!("{HEAD},u_arm\n0,0,0,0,0,0,0,0,0,0\n");
    assert!(err(&twice).contains("line 1: the header names column `u_arm` more than once"), "{}", err(&twice));
    let far = format!("{HEAD},tip_x_m,tip_y_m,tip_z_m\n0,0,0,0,0,0,0,0,0,1e300,0,0\n");
    assert!(err(&far).contains("line 2: column tip_x_m: 1e300 is beyond ±100 m"), "{}", err(&far));
}

/// A logger without the swing: its columns are absent, the other joints read as usual.
#[test]
fn a_log_without_swing_and_a_100_hz_log_resampled() {
    let text = "t_s,u_boom,q_boom_rad,u_arm,q_arm_rad,u_bucket,q_bucket_rad\n\
                0,0,0.1,0,-1.5,0,0\n0.01,1,0.1,0,-1.5,0,0\n0.02,1,0.11,0,-1.5,0,0\n0.03,0,0.12,0,-1.5,0,0\n\
                0.04,0,0.13,0,-1.5,0,0\n0.05,0,0.14,0,-1.5,0,0\n";
    let log = Log::parse("l.csv", text).unwrap();
    assert_eq!(log.joints, [false, true, true, true]);
    assert_eq!(log.segments[0].q[2], [0.0, 0.11, -1.5, 0.0]);
    assert_eq!(Log::parse("again.csv", &log.to_csv()).unwrap(), log);
    let r = log.resampled("l.csv", 0.05).unwrap();
    assert_eq!(r.segments[0].t_s, [0.0, 0.05]);
    // the command held for 2 of the 5 periods ending at 0.05 s
    assert!((r.segments[0].u[1][1] - 0.4).abs() < 1e-12);
    assert_eq!(r.segments[0].q[1], [0.0, 0.14, -1.5, 0.0]);
    assert!(log.resampled("l.csv", 0.035).unwrap_err().to_string().contains("whole fraction"));
    // a clock 6 ppm slow: resampled as 10 ms, joined with a file 11 ppm slow
    let slow = |ppm: f64| {
        let rows: String = (0..6)
            .map(|i| format!("{},1,{},0,-1.5,0,0\n", i as f64 * 0.01 * (1.0 - ppm * 1e-6), 0.1 * i as f64))
            .collect();
        format!("t_s,u_boom,q_boom_rad,u_arm,q_arm_rad,u_bucket,q_bucket_rad\n{rows}")
    };
    let dir = std::env::temp_dir().join(format!("exc_clock_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let files = [6.0, 11.0].map(|ppm| dir.join(format!("{ppm}.csv")));
    for (f, ppm) in files.iter().zip([6.0, 11.0]) {
        std::fs::write(f, slow(ppm)).unwrap();
    }
    let joined = Log::load_all(&files).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(joined.segments.len(), 2);
    let r = joined.resampled("l.csv", 0.05).unwrap();
    assert_eq!((r.dt_s, r.segments[1].q[1][1]), (0.05, 0.5));
    let one_sided = "t_s,u_boom,q_arm_rad\n0,0,0\n";
    assert_eq!(log.jitter_percent, 0.0);
    // ±2 ms of jitter at 100 Hz (it was refused as "not one constant rate"): on the grid,
    // angles interpolated (here linear in t, so exact), the command the last one set
    let t = [0.0, 0.012, 0.021, 0.029, 0.04, 0.05];
    let rows: String = t.iter().enumerate().map(|(i, t)| format!("{t},{},{},0,-1.5,0,0\n", i % 2, 0.1 + t)).collect();
    let jittery = Log::parse("j.csv", &format!("t_s,u_boom,q_boom_rad,u_arm,q_arm_rad,u_bucket,q_bucket_rad\n{rows}"));
    let jittery = jittery.unwrap();
    assert!((jittery.dt_s - 0.01).abs() < 1e-12 && (jittery.jitter_percent - 20.0).abs() < 1e-6);
    let seg = &jittery.segments[0];
    assert_eq!(seg.len(), 6);
    for (i, (t, q)) in seg.t_s.iter().zip(&seg.q).enumerate() {
        assert!((t - 0.01 * i as f64).abs() < 1e-12 && (q[1] - (0.1 + t)).abs() < 1e-12, "{i}: {t} {q:?}");
    }
    // the last row sent at or before each grid time: 0, 0, 0.012, 0.029, 0.04, 0.05 s
    assert_eq!(seg.u.iter().map(|u| u[1]).collect::<Vec<_>>(), [0.0, 0.0, 1.0, 1.0, 0.0, 1.0]);
    assert!(Log::parse("l.csv", one_sided).unwrap_err().to_string().contains("no column `q_boom_rad`"));
}

#[test]
fn bad_logs_name_the_line_and_column() {
    let err = |text: &str| Log::parse("l.csv", text).unwrap_err().to_string();
    assert!(err("t_s,u_swing\n0,0\n").contains("line 1: the header has no column `q_swing_rad`"));
    assert!(err(&format!("{HEAD}\n0,0,0,0,0,0,0,0,x\n")).contains("line 2: column q_bucket_rad: `x`"));
    assert!(err(&format!("{HEAD}\n0,0,0,0,1.5,0,0,0,0\n")).contains("outside the command range"));
    assert!(err(&format!("{HEAD}\n0,0,0,0,0,0,0,0,inf\n")).contains("not finite"));
    let gap = format!("{HEAD}\n0,0,0,0,0,0,0,0,0\n0.05,0,0,0,0,0,0,0,0\n0.1,0,0,0,0,0,0,0,0\n0.3,0,0,0,0,0,0,0,0\n");
    assert!(err(&gap).contains("line 5: t_s goes from 0.1 to 0.3 s"), "{}", err(&gap));
    // in a second segment (a repeated header), the line counts from the file's start
    let second = format!(
        "{HEAD}\n0,0,0,0,0,0,0,0,0\n0.05,0,0,0,0,0,0,0,0\n{HEAD}\n0,0,0,0,0,0,0,0,0\n0.05,0,0,0,0,0,0,0,0\n0.2,0,0,0,0,0,0,0,0\n"
    );
    assert!(err(&second).contains("line 7: t_s goes from 0.05 to 0.2 s"), "{}", err(&second));
    let ns = format!("{HEAD}\n1766620800000000000,0,0,0,0,0,0,0,0\n");
    assert!(err(&ns).contains("line 2: column t_s: 1.7666208e18 is beyond ±1e10 s"), "{}", err(&ns));
    assert!(err(&format!("{HEAD},tip_x_m\n")).contains("all three"));
    assert!(err(&format!("{HEAD}\n")).contains("no rows"));
}
