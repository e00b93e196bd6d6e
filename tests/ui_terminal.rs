//! Terminal guard logic that can be checked without a terminal: restoring is idempotent and
//! harmless when the terminal was never taken, and the panic hook restores before the message
//! prints. (One test touches the process-wide panic hook, so this file has its own binary.)

use std::panic;
use std::sync::{Arc, Mutex};

use cfswarm::ui::terminal::{self, TerminalSession, restoring_hook};

#[test]
fn restore_without_a_terminal_is_a_no_op_every_time() {
    for _ in 0..3 {
        assert!(terminal::restore().is_ok());
    }
    let session = TerminalSession::new();
    let mut out = Vec::new();
    assert!(matches!(session.restore_to(&mut out, || Ok(())), Ok(false)));
    assert!(out.is_empty());
}

#[test]
fn panic_hook_restores_before_the_message_and_only_once() {
    let order = Arc::new(Mutex::new(Vec::<String>::new()));
    let session = Arc::new(TerminalSession::new());
    session.begin();

    let (o1, s1) = (order.clone(), session.clone());
    let restore = move || {
        let mut out = Vec::new();
        if let Ok(true) = s1.restore_to(&mut out, || Ok(())) {
            o1.lock().map(|mut v| v.push("restored".into())).ok();
        }
    };
    let o2 = order.clone();
    let previous: Box<dyn Fn(&panic::PanicHookInfo<'_>) + Send + Sync> = Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .unwrap_or_default();
        o2.lock()
            .map(|mut v| v.push(format!("message: {msg}")))
            .ok();
    });

    let saved = panic::take_hook();
    panic::set_hook(restoring_hook(restore, previous));
    let first = panic::catch_unwind(|| panic!("boom"));
    let second = panic::catch_unwind(|| panic!("again"));
    panic::set_hook(saved);

    assert!(first.is_err() && second.is_err());
    let order = order.lock().map(|v| v.clone()).unwrap_or_default();
    assert_eq!(
        order,
        vec!["restored", "message: boom", "message: again"],
        "restored first, and the second panic finds nothing left to restore"
    );
    assert!(!session.is_active());
}

#[test]
fn installing_the_hook_twice_is_harmless() {
    terminal::install_panic_hook();
    terminal::install_panic_hook();
    assert!(terminal::restore().is_ok());
}
