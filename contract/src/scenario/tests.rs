use super::*;

const BASE: &str = r#"
name = "t3"
dt = 0.001
duration = 10.0
[formation]
radius = 5.0
omega = 0.2
[target]
x0 = [0.0, 0.0, 0.0, 0.0]
[wind]
theta = ["1", "sin(0.5t)"]
[[uav]]
id = 1
p0 = [-2.0, -8.0]
kappa = [[0.3, 0.2], [0.1, -0.2]]
[[uav]]
id = 2
p0 = [0.0, -8.0]
[[uav]]
id = 3
p0 = [2.0, -8.0]
[[links]]
from = 0.0
until = 5.0
edges = [[1, 2], [2, 3]]
pinned = [1]
[[links]]
from = 5.0
edges = [[2, 3], [3, 1]]
pinned = [2]
"#;

fn load(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml(text, Path::new("scenarios/t3.toml"))
}

fn invalid(text: &str) -> (String, String) {
    match load(text) {
        Err(ScenarioError::Invalid { file, field, problem }) => {
            assert_eq!(file, Path::new("scenarios/t3.toml"));
            (field, problem)
        }
        other => panic!("expected a validation error, got {other:?}"),
    }
}

fn parse_error(text: &str) -> String {
    match load(text) {
        Err(e @ ScenarioError::Parse { .. }) => e.to_string(),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn the_base_scenario_is_valid() {
    let s = load(BASE).expect("valid");
    assert_eq!(s.n(), 3);
    assert_eq!(s.ticks(), 10_000);
    assert_eq!(s.links_at(7.0).pinned, vec![UavId::lit(2)]);
    assert_eq!(s.links_at(0.0).pinned, vec![UavId::lit(1)]);
    let plan = s.plan();
    assert_eq!(plan.wind_theta.len(), 2);
}

#[test]
fn unknown_keys_are_rejected_with_their_name() {
    let e = parse_error(&BASE.replace("radius = 5.0", "radius = 5.0\nradious = 4.0"));
    assert!(e.contains("scenarios/t3.toml") && e.contains("radious"), "{e}");
}

#[test]
fn wrong_types_are_rejected_with_the_field() {
    let e = parse_error(&BASE.replace("dt = 0.001", "dt = \"fast\""));
    assert!(e.contains("dt"), "{e}");
}

#[test]
fn non_positive_dt_duration_and_radius_are_rejected() {
    assert_eq!(invalid(&BASE.replace("dt = 0.001", "dt = 0.0")).0, "dt");
    assert_eq!(invalid(&BASE.replace("duration = 10.0", "duration = -1.0")).0, "duration");
    assert_eq!(invalid(&BASE.replace("radius = 5.0", "radius = 0.0")).0, "formation.radius");
}

#[test]
fn the_reformation_pin_is_turned_off_only_where_there_is_one() {
    let head = BASE.split("[[uav]]").next().unwrap_or_default();
    let with = |gains: &str| BASE.replacen(head, &format!("{head}[gains]\n{gains}\n\n"), 1);
    let (field, problem) = invalid(&with("reform_pin = false"));
    assert_eq!(field, "gains.reform_pin");
    assert!(problem.contains("only the robust protocol"), "{problem}");
    let s = load(&with("protocol = \"robust\"\nreform_pin = false")).expect("robust");
    assert!(!s.gains.reform_pin);
    assert!(load(BASE).expect("base").gains.reform_pin, "on by default");
}

#[test]
fn a_scenario_without_uavs_is_rejected() {
    let head = BASE.split("[[uav]]").next().unwrap_or_default();
    let text = format!("uav = []\n{head}[[links]]\nfrom = 0.0\nedges = []\npinned = [1]\n");
    let (field, problem) = invalid(&text);
    assert_eq!(field, "uav");
    assert!(problem.contains("N = 0"), "{problem}");
}

#[test]
fn links_to_unknown_uavs_are_rejected() {
    let (field, problem) = invalid(&BASE.replace("edges = [[1, 2], [2, 3]]", "edges = [[1, 2], [2, 7]]"));
    assert_eq!(field, "links[0].edges[1][1]");
    assert!(problem.contains("UAV 7 does not exist"), "{problem}");
    let (field, _) = invalid(&BASE.replace("pinned = [2]", "pinned = [4]"));
    assert_eq!(field, "links[1].pinned[0]");
}

#[test]
fn overlapping_and_gapped_intervals_are_rejected() {
    let (field, problem) = invalid(&BASE.replace("from = 5.0", "from = 4.0"));
    assert_eq!(field, "links[1].from");
    assert!(problem.contains("overlaps"), "{problem}");
    let (field, problem) = invalid(&BASE.replace("from = 5.0", "from = 6.0"));
    assert_eq!(field, "links[1].from");
    assert!(problem.contains("gap"), "{problem}");
    let (field, problem) = invalid(&BASE.replace("from = 0.0\nuntil = 5.0", "from = 1.0\nuntil = 5.0"));
    assert_eq!(field, "links[0].from");
    assert!(problem.contains("gap"), "{problem}");
}

#[test]
fn a_schedule_that_ends_before_the_mission_is_rejected() {
    let text = BASE.replace("from = 5.0\nedges", "from = 5.0\nuntil = 8.0\nedges");
    let (field, problem) = invalid(&text);
    assert_eq!(field, "links[1].until");
    assert!(problem.contains("ends at 8"), "{problem}");
}

#[test]
fn an_interval_in_which_no_uav_sees_the_target_is_rejected() {
    let (field, problem) = invalid(&BASE.replace("pinned = [2]", "pinned = []"));
    assert_eq!(field, "links[1].pinned");
    assert!(problem.contains("no UAV sees the target"), "{problem}");
}

#[test]
fn kappa_shapes_must_match_their_base_functions() {
    let (field, problem) = invalid(&BASE.replace("kappa = [[0.3, 0.2], [0.1, -0.2]]", "kappa = [[0.3], [0.1]]"));
    assert_eq!(field, "uav[0].kappa[0]");
    assert!(problem.contains("wind.theta"), "{problem}");
    let (field, _) = invalid(&BASE.replace("kappa = [[0.3, 0.2], [0.1, -0.2]]", "kappa = [[0.3, 0.2]]"));
    assert_eq!(field, "uav[0].kappa");
    let text = BASE.replace(
        "x0 = [0.0, 0.0, 0.0, 0.0]",
        "x0 = [0.0, 0.0, 0.0, 0.0]\ntheta = [\"sin(t)\"]\nkappa = [[1.0, 2.0], [0.0, 0.0]]",
    );
    let (field, _) = invalid(&text);
    assert_eq!(field, "target.kappa[0]");
    let text = BASE.replace("x0 = [0.0, 0.0, 0.0, 0.0]", "x0 = [0.0, 0.0, 0.0, 0.0]\ntheta = [\"sin(t)\"]");
    assert_eq!(invalid(&text).0, "target.kappa");
}

#[test]
fn malformed_base_functions_are_parse_errors() {
    let e = parse_error(&BASE.replace("\"sin(0.5t)\"", "\"tan(t)\""));
    assert!(e.contains("tan(t)"), "{e}");
}

#[test]
fn uav_ids_must_run_in_order() {
    let (field, _) = invalid(&BASE.replace("id = 2", "id = 5"));
    assert_eq!(field, "uav[1].id");
}

#[test]
fn faults_must_name_existing_uavs_and_fall_inside_the_mission() {
    let (field, _) = invalid(&format!("{BASE}\n[[faults]]\nkind = \"kill\"\nuav = 9\nat = 1.0\n"));
    assert_eq!(field, "faults[0].uav");
    let (field, _) = invalid(&format!("{BASE}\n[[faults]]\nkind = \"kill\"\nuav = 2\nat = 11.0\n"));
    assert_eq!(field, "faults[0].at");
    let (field, _) = invalid(&format!("{BASE}\n[[faults]]\nkind = \"actuator\"\nuav = 2\nat = 1.0\nomega = 1.5\n"));
    assert_eq!(field, "faults[0].omega");
}

#[test]
fn expectation_windows_must_lie_inside_the_mission() {
    let (field, _) =
        invalid(&format!("{BASE}\n[[expect]]\nkind = \"max_error_below\"\nfrom = 5.0\nuntil = 20.0\nlimit = 0.5\n"));
    assert_eq!(field, "expect[0]");
}

#[test]
fn seeded_random_kills_are_reproducible_and_spare_the_listed_uavs() {
    let text = format!("{BASE}\n[random_kills]\ncount = 2\nfrom = 2.0\nuntil = 3.0\nseed = 7\nspare = [1]\n");
    let s = load(&text).expect("valid");
    let a = s.all_faults();
    assert_eq!(a, s.all_faults());
    assert_eq!(a.len(), 2);
    for f in &a {
        match f {
            Fault::Kill { uav, at } => {
                assert_ne!(*uav, UavId::lit(1));
                assert!((2.0..3.0).contains(at));
            }
            other => panic!("unexpected {other:?}"),
        }
    }
}

#[test]
fn every_shipped_scenario_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).expect("scenarios/ exists") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
            count += 1;
        }
    }
    assert!(count >= 10, "only {count} scenarios found in {}", dir.display());
}

#[test]
fn share_channels_admit_every_uav_ever_linked_plus_two_dead_ports() {
    // t3: UAV 1 is linked to 2 in the first interval and to 3 in the second: both count.
    assert_eq!(load(BASE).expect("valid").share_subscribers(), 2 + 2);
    // A star of five: UAV 1 has four neighbours, the others one.
    let star = BASE.replace(
        "[[uav]]\nid = 3",
        "[[uav]]\nid = 4\np0 = [4.0, -8.0]\n[[uav]]\nid = 5\np0 = [6.0, -8.0]\n[[uav]]\nid = 3",
    );
    let star = star
        .replace("edges = [[1, 2], [2, 3]]", "edges = [[1, 2], [1, 3], [1, 4], [1, 5]]")
        .replace("edges = [[2, 3], [3, 1]]", "edges = [[1, 2], [1, 3], [1, 4], [1, 5]]");
    // (ids must run in order: put UAV 3 back before 4 and 5)
    let star = star.replace(
        "[[uav]]\nid = 4\np0 = [4.0, -8.0]\n[[uav]]\nid = 5\np0 = [6.0, -8.0]\n[[uav]]\nid = 3\np0 = [2.0, -8.0]",
        "[[uav]]\nid = 3\np0 = [2.0, -8.0]\n[[uav]]\nid = 4\np0 = [4.0, -8.0]\n[[uav]]\nid = 5\np0 = [6.0, -8.0]",
    );
    assert_eq!(load(&star).expect("valid").share_subscribers(), 4 + 2);
    // The rings: at most four neighbours each, however many UAVs.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    for m in ["ring16", "ring64", "ring128"] {
        let s = Scenario::load(&dir.join(format!("{m}.toml"))).expect("loads");
        assert_eq!(s.share_subscribers(), 4 + 2, "{m}");
    }
}

#[test]
fn a_typo_inside_an_array_of_tables_is_reported_at_its_own_line() {
    // The parser's span points at `[[faults]]`; the error must name the typo's line.
    let text = format!("{BASE}\n[[faults]]\nkind = \"kill\"\nuav = 2\natt = 1.0\n");
    let line = text.lines().position(|l| l.starts_with("att =")).expect("typo line") + 1;
    let e = parse_error(&text);
    assert!(e.contains(&format!("line {line}, column 1 (`att = 1.0`)")), "{e}");
    assert!(e.contains("unknown field `att`"), "{e}");
    // A key that a later table sets is not taken for this table's typo.
    let text = format!(
        "{BASE}\n[[faults]]\nkind = \"kill\"\nuav = 2\nattt = 1.0\n[[faults]]\nkind = \"kill\"\nuav = 3\nat = 2.0\n"
    );
    let line = text.lines().position(|l| l.starts_with("attt =")).expect("typo line") + 1;
    assert!(parse_error(&text).contains(&format!("line {line}, column 1")), "{}", parse_error(&text));
    // Elsewhere the parser's own span stands.
    let text = BASE.replacen("dt =", "dtt =", 1);
    let line = text.lines().position(|l| l.starts_with("dtt =")).expect("typo line") + 1;
    assert!(parse_error(&text).contains(&format!("line {line}, column 1")), "{}", parse_error(&text));
}
