//! The Zenoh session between the two PCs: the perception PC's gateway listens, the robot PC's
//! connects, both by the addresses `[hosts]` names; no multicast scouting (a lab's network is
//! not ours to announce on), TCP only.

use std::net::SocketAddr;

use stack_config::HostsConfig;

/// Which gateway this is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Robot,
    Perception,
}

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("the Zenoh configuration {key}: {detail}")]
    Config { key: &'static str, detail: String },
    #[error("cannot open the Zenoh session ({what}): {detail}")]
    Open { what: String, detail: String },
    #[error("Zenoh: {0}")]
    Zenoh(String),
}

/// The key the queries go by: one per stack (its iceoryx2 namespace), so two stacks on one
/// network never answer each other.
pub fn query_key(namespace: &str) -> String {
    format!("untangle/{namespace}/perception/query")
}

fn endpoint(address: SocketAddr) -> String {
    format!("[\"tcp/{address}\"]")
}

/// The session's configuration for `side`.
pub fn config(side: Side, hosts: &HostsConfig) -> Result<zenoh::Config, LinkError> {
    let mut c = zenoh::Config::default();
    let mut set = |key: &'static str, value: String| {
        c.insert_json5(key, &value).map_err(|e| LinkError::Config {
            key,
            detail: e.to_string(),
        })
    };
    set("mode", "\"peer\"".into())?;
    set("scouting/multicast/enabled", "false".into())?;
    match side {
        Side::Perception => {
            set("listen/endpoints", endpoint(hosts.perception_listen))?;
            set("connect/endpoints", "[]".into())?;
        }
        Side::Robot => {
            set("listen/endpoints", "[]".into())?;
            set("connect/endpoints", endpoint(hosts.perception_address))?;
            // Up without the perception PC: the session connects in the background, and again
            // after the link is lost, every 0.25-1 s; a query meanwhile is refused with the
            // reason. (A timeout of 0 would mean one try only, and no connection ever after a
            // failed first one.)
            set("connect/timeout_ms", "-1".into())?;
            set("connect/exit_on_failure", "false".into())?;
            set(
                "connect/retry",
                "{\"period_init_ms\": 250, \"period_max_ms\": 1000, \"period_increase_factor\": 2}"
                    .into(),
            )?;
        }
    }
    Ok(c)
}

/// Opens this side's session.
pub fn open(side: Side, hosts: &HostsConfig) -> Result<zenoh::Session, LinkError> {
    use zenoh::Wait;
    let what = match side {
        Side::Perception => format!("listening on tcp/{}", hosts.perception_listen),
        Side::Robot => format!("connecting to tcp/{}", hosts.perception_address),
    };
    zenoh::open(config(side, hosts)?)
        .wait()
        .map_err(|e| LinkError::Open {
            what,
            detail: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_side_listens_or_connects_where_the_config_says() {
        let hosts = stack_config::StackConfig::defaults().unwrap().hosts;
        let robot = config(Side::Robot, &hosts).unwrap();
        assert_eq!(
            robot.get_json("connect/endpoints").unwrap(),
            format!("[\"tcp/{}\"]", hosts.perception_address)
        );
        assert_eq!(robot.get_json("listen/endpoints").unwrap(), "[]");
        // Connects in the background and after a loss, never once only.
        assert_eq!(robot.get_json("connect/timeout_ms").unwrap(), "-1");
        assert_eq!(robot.get_json("connect/exit_on_failure").unwrap(), "false");
        let perception = config(Side::Perception, &hosts).unwrap();
        assert_eq!(
            perception.get_json("listen/endpoints").unwrap(),
            format!("[\"tcp/{}\"]", hosts.perception_listen)
        );
        for c in [&robot, &perception] {
            assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        }
        assert_eq!(query_key("untangle"), "untangle/untangle/perception/query");
    }
}
