//! The admin console: one command per line on stdin. Parsing is pure ([`parse`]); the server
//! loop executes the commands. Unknown or malformed input gets the help text back, never a
//! crash.

use std::path::PathBuf;

/// What an operator can ask for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AdminCommand {
    Help,
    /// Players, tick statistics, uptime.
    Status,
    /// Disconnect a client (by client id) with a reason.
    Kick {
        client: u32,
        reason: String,
    },
    /// A message to every client.
    Say(String),
    /// Switch to another map (clients reload).
    Map(PathBuf),
    /// Write a checkpoint now.
    Checkpoint,
    /// Shut down after a countdown (the configured one when absent) with a reason.
    Shutdown {
        seconds: Option<u32>,
        reason: Option<String>,
    },
    ShutdownCancel,
    /// Start recording a demo (to a new file in the state directory when no file is named).
    RecordStart(Option<PathBuf>),
    RecordStop,
    /// What is being recorded.
    RecordStatus,
    /// Ask Agones to reserve the server for maintenance (seconds; 0: until `unreserve`).
    Reserve(u32),
    /// Ask Agones to mark the server Ready again.
    Unreserve,
}

pub const HELP: &str = "\
commands:
  status                          players, tick times, uptime
  kick <client> [reason]          disconnect a client
  say <message>                   message every client
  map <file>                      switch map (.glb/.gltf)
  checkpoint                      write a checkpoint now
  record start [file]             record a demo (default: the state directory)
  record stop                     stop recording
  record                          what is being recorded
  shutdown [seconds] [reason]     shut down after a countdown
  shutdown cancel                 cancel a pending shutdown
  reserve [seconds]               Agones: reserve for maintenance (0 or none: until unreserve)
  unreserve                       Agones: Ready again
  help                            this text";

/// Longest line accepted (longer lines are refused whole).
pub const MAX_LINE: usize = 1024;

/// Parses one console line. `Ok(None)` for a blank line; `Err` carries the message to print
/// (the reason and the help text).
pub fn parse(line: &str) -> Result<Option<AdminCommand>, String> {
    if line.len() > MAX_LINE {
        return Err(format!("line longer than {MAX_LINE} bytes ignored\n{HELP}"));
    }
    let line = line.trim();
    if line.is_empty() {
        return Ok(None);
    }
    let (word, rest) = match line.split_once(char::is_whitespace) {
        Some((w, r)) => (w, r.trim()),
        None => (line, ""),
    };
    let fail = |why: &str| Err(format!("{why}\n{HELP}"));
    let command = match word.to_ascii_lowercase().as_str() {
        "help" | "?" => AdminCommand::Help,
        "status" if rest.is_empty() => AdminCommand::Status,
        "status" => return fail("status takes no arguments"),
        "checkpoint" if rest.is_empty() => AdminCommand::Checkpoint,
        "checkpoint" => return fail("checkpoint takes no arguments"),
        "kick" => {
            let (id, reason) = match rest.split_once(char::is_whitespace) {
                Some((id, reason)) => (id, reason.trim()),
                None => (rest, ""),
            };
            let Ok(client) = id.parse::<u32>() else {
                return fail("kick needs a client id (see `status`)");
            };
            let reason = if reason.is_empty() {
                "kicked by the operator".to_string()
            } else {
                reason.to_string()
            };
            AdminCommand::Kick { client, reason }
        }
        "record" => match rest.split_once(char::is_whitespace) {
            _ if rest.is_empty() => AdminCommand::RecordStatus,
            _ if rest.eq_ignore_ascii_case("start") => AdminCommand::RecordStart(None),
            _ if rest.eq_ignore_ascii_case("stop") => AdminCommand::RecordStop,
            Some((verb, file)) if verb.eq_ignore_ascii_case("start") => {
                AdminCommand::RecordStart(Some(PathBuf::from(file.trim())))
            }
            _ => return fail("record takes `start [file]` or `stop`"),
        },
        "reserve" if rest.is_empty() => AdminCommand::Reserve(0),
        "reserve" => match rest.parse::<u32>() {
            Ok(s) if s <= 86_400 => AdminCommand::Reserve(s),
            _ => return fail("reserve takes a number of seconds, at most 86400"),
        },
        "unreserve" if rest.is_empty() => AdminCommand::Unreserve,
        "unreserve" => return fail("unreserve takes no arguments"),
        "say" if !rest.is_empty() => AdminCommand::Say(rest.to_string()),
        "say" => return fail("say needs a message"),
        "map" if !rest.is_empty() => AdminCommand::Map(PathBuf::from(rest)),
        "map" => return fail("map needs a file"),
        "shutdown" => {
            if rest.eq_ignore_ascii_case("cancel") {
                AdminCommand::ShutdownCancel
            } else if rest.is_empty() {
                AdminCommand::Shutdown {
                    seconds: None,
                    reason: None,
                }
            } else {
                let (first, tail) = match rest.split_once(char::is_whitespace) {
                    Some((f, t)) => (f, t.trim()),
                    None => (rest, ""),
                };
                match first.parse::<u32>() {
                    Ok(s) if s <= 3600 => AdminCommand::Shutdown {
                        seconds: Some(s),
                        reason: (!tail.is_empty()).then(|| tail.to_string()),
                    },
                    Ok(_) => return fail("shutdown countdown is at most 3600 seconds"),
                    // No number: the whole rest is the reason.
                    Err(_) => AdminCommand::Shutdown {
                        seconds: None,
                        reason: Some(rest.to_string()),
                    },
                }
            }
        }
        other => return fail(&format!("unknown command `{other}`")),
    };
    Ok(Some(command))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_parse() {
        assert_eq!(parse("  status "), Ok(Some(AdminCommand::Status)));
        assert_eq!(parse(""), Ok(None));
        assert_eq!(
            parse("kick 7 too many teabags"),
            Ok(Some(AdminCommand::Kick {
                client: 7,
                reason: "too many teabags".into()
            }))
        );
        assert_eq!(
            parse("kick 3"),
            Ok(Some(AdminCommand::Kick {
                client: 3,
                reason: "kicked by the operator".into()
            }))
        );
        assert_eq!(
            parse("say hello  all"),
            Ok(Some(AdminCommand::Say("hello  all".into())))
        );
        assert_eq!(
            parse("map maps/x.glb"),
            Ok(Some(AdminCommand::Map("maps/x.glb".into())))
        );
        assert_eq!(
            parse("shutdown 30 maintenance window"),
            Ok(Some(AdminCommand::Shutdown {
                seconds: Some(30),
                reason: Some("maintenance window".into())
            }))
        );
        assert_eq!(
            parse("shutdown update"),
            Ok(Some(AdminCommand::Shutdown {
                seconds: None,
                reason: Some("update".into())
            }))
        );
        assert_eq!(
            parse("SHUTDOWN cancel"),
            Ok(Some(AdminCommand::ShutdownCancel))
        );
        assert_eq!(parse("checkpoint"), Ok(Some(AdminCommand::Checkpoint)));
        assert_eq!(parse("record"), Ok(Some(AdminCommand::RecordStatus)));
        assert_eq!(
            parse("record start"),
            Ok(Some(AdminCommand::RecordStart(None)))
        );
        assert_eq!(
            parse("record start  demos/final match.edemo "),
            Ok(Some(AdminCommand::RecordStart(Some(
                "demos/final match.edemo".into()
            ))))
        );
        assert_eq!(parse("record STOP"), Ok(Some(AdminCommand::RecordStop)));
        assert_eq!(parse("reserve"), Ok(Some(AdminCommand::Reserve(0))));
        assert_eq!(parse("reserve 600"), Ok(Some(AdminCommand::Reserve(600))));
        assert_eq!(parse("unreserve"), Ok(Some(AdminCommand::Unreserve)));
    }

    #[test]
    fn bad_input_gets_help_not_a_crash() {
        for line in [
            "frobnicate",
            "kick",
            "kick bob",
            "say",
            "map",
            "status now",
            "shutdown 99999",
            "record play",
            "record stop now",
            "reserve soon",
            "reserve -1",
            "reserve 100000",
            "unreserve now",
        ] {
            let e = parse(line).unwrap_err();
            assert!(e.contains("commands:"), "{line}: {e}");
        }
        assert!(parse(&"x".repeat(5000)).is_err());
        assert!(parse("\u{0}\u{1b}[2J").is_err());
    }
}
