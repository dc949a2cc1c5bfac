//! A test namespace leaves nothing behind: once its nodes are gone, `remove_namespace` removes
//! iceoryx2's files of it (in /dev/shm and /tmp/iceoryx2), and refuses while a node lives.

use bus::ipc::{IpcNode, NamespaceCleanupError, StreamSettings, remove_namespace};
use bus::messages::ArmState;

/// Files of `namespace` under the places iceoryx2 writes to.
fn files_of(namespace: &str) -> Vec<String> {
    let prefix = format!("{namespace}_");
    let mut found = Vec::new();
    let mut visit = vec![std::path::PathBuf::from("/dev/shm"), "/tmp/iceoryx2".into()];
    while let Some(dir) = visit.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            if path.is_dir() {
                visit.push(path);
            } else if e.file_name().to_string_lossy().starts_with(&prefix) {
                found.push(path.display().to_string());
            }
        }
    }
    found
}

#[test]
fn a_namespace_whose_nodes_are_gone_leaves_no_file() {
    let namespace = format!("t_bus_cleanup_{}", std::process::id());
    let settings = StreamSettings {
        namespace: namespace.clone(),
        max_subscribers: 4,
        max_publishers: 2,
        subscriber_buffer: 2,
        max_loaned: 2,
    };
    let node = IpcNode::new("cleanup_probe", settings).unwrap();
    let publisher = node.publisher::<ArmState>("untangle/arm/state").unwrap();
    assert!(!files_of(&namespace).is_empty(), "the node made no file");
    assert!(matches!(
        remove_namespace(&namespace),
        Err(NamespaceCleanupError::InUse { alive: 1, .. })
    ));
    drop(publisher);
    drop(node);
    remove_namespace(&namespace).unwrap();
    assert_eq!(files_of(&namespace), Vec::<String>::new());
}
