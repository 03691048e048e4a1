//! End to end: a model whose names are contextual keywords (a port type `Stream`, ports `Inlet`
//! and `Outlet`, variables `Flow` and `Rate`, a parameter `Default`, a controller target
//! `Target`) flattens and compiles, and its names reach the flat model as written.

use gmpc_compiler::flatten::flatten;
use gmpc_compiler::{Library, compile};

const TEXT: &str = r#"
TYPE
  Flow = 1.0 : -1E9 : 1E9 UNIT = "kg/s"
  Level = 1.0 : -1E9 : 1E9 UNIT = "m"
END
PORT_TYPE Stream
  Flow AS Flow
END
MODEL Tank
  PARAMETER
    Default AS REAL DEFAULT 2.0 UNIT = "kg/m"
    Rate AS REAL DEFAULT 0.5 UNIT = "kg/(m*s)"
  VARIABLE
    Lower AS Level DEFAULT 0.5 LOWER 0
  PORT
    Inlet AS INLET Stream
    Outlet AS OUTLET Stream
  EQUATION
    Default * $Lower = Inlet.Flow - Outlet.Flow ;
    Outlet.Flow = Rate * Lower ;
END
MODEL Train
  UNIT Step AS ARRAY(3) OF Tank
  TOPOLOGY
    FOR i := 1 TO 2 DO Step(i).Outlet -> Step(i + 1).Inlet ; END
END
PROCESS P
  UNIT Flow AS Train
  ASSIGN Flow.Step(1).Inlet.Flow := 1.0 ;
  INITIAL STEADY_STATE
  CONTROLLER Target
    SAMPLE 1 ;
    PREDICTION 10 ;
    CONTROL 2 ;
    MANIPULATED Flow.Step(1).Inlet.Flow LOWER 0 UPPER 2 RATE 0.5 ;
    CONTROLLED Flow.Step(3).Lower TARGET Target := 2.5 WEIGHT 1 ;
  END
  SCHEDULE SEQUENCE ACTIVATE Target CONTINUE FOR 5 END
END
"#;

#[test]
fn names_that_are_contextual_keywords_flatten_and_compile() {
    let library = Library::single("t.gpm", TEXT);
    let model = flatten(&library, None).unwrap_or_else(|d| panic!("{d:#?}"));
    for name in [
        "Flow.Step(1).Inlet.Flow",
        "Flow.Step(3).Outlet.Flow",
        "Flow.Step(2).Lower",
    ] {
        assert!(model.var_by_name(name).is_some(), "no variable `{name}`");
    }
    // 3 tanks x (Lower, Inlet.Flow, Outlet.Flow); 2 equations per tank and 2 connections.
    assert_eq!(model.vars.len(), 9);
    assert_eq!(model.eqs.len(), 8);
    compile(&library, None).unwrap_or_else(|d| panic!("{d:#?}"));
}
