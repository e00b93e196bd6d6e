//! Crazyflie link URIs as written in profiles and on the command line.
//!
//! - `sim://NAME` — an in-process virtual Crazyflie (NAME: letters, digits, `-`, `_`);
//! - `udp://HOST:PORT` — a CRTP-over-UDP peer (CrazySim, `cfswarm sim`);
//! - `radio://…`, `usb://…` — real hardware, handed to crazyflie-link unchanged.

use std::fmt;

/// A parsed link URI.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum LinkUri {
    /// In-process virtual Crazyflie, reached through virtual Crazyradio `radio`
    /// (`sim://NAME?radio=N`, default 0: drones with the same `radio` share one).
    Sim { name: String, radio: u8 },
    /// CRTP over UDP, one packet per datagram.
    Udp { host: String, port: u16 },
    /// Crazyradio (`radio://0/80/2M/E7E7E7E7E7`), passed to crazyflie-link.
    Radio(String),
    /// USB cable (`usb://0`), passed to crazyflie-link.
    Usb(String),
}

impl LinkUri {
    /// Parse a URI; the error says what form was expected.
    pub fn parse(text: &str) -> Result<Self, String> {
        let text = text.trim();
        let Some((scheme, rest)) = text.split_once("://") else {
            return Err(format!(
                "`{text}` is not a link URI; expected sim://NAME, udp://HOST:PORT, radio://… or usb://…"
            ));
        };
        match scheme {
            "sim" => {
                let (rest, radio) = match rest.split_once('?') {
                    None => (rest, 0),
                    Some((name, query)) => {
                        let radio = query
                            .strip_prefix("radio=")
                            .and_then(|n| n.parse::<u8>().ok())
                            .ok_or_else(|| {
                                format!(
                                    "`{text}`: the only sim URI option is radio=N (0–255), e.g. sim://cf1?radio=1"
                                )
                            })?;
                        (name, radio)
                    }
                };
                if rest.is_empty()
                    || !rest
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
                {
                    return Err(format!(
                        "`{text}`: a sim URI names the virtual drone with letters, digits, - or _ (e.g. sim://cf1)"
                    ));
                }
                Ok(Self::Sim {
                    name: rest.to_string(),
                    radio,
                })
            }
            "udp" => {
                let Some((host, port)) = rest.rsplit_once(':') else {
                    return Err(format!("`{text}`: expected udp://HOST:PORT"));
                };
                if host.is_empty() {
                    return Err(format!(
                        "`{text}`: the host is missing (udp://127.0.0.1:19850)"
                    ));
                }
                let port: u16 = port
                    .trim_end_matches('/')
                    .parse()
                    .map_err(|_| format!("`{text}`: `{port}` is not a UDP port (1–65535)"))?;
                if port == 0 {
                    return Err(format!("`{text}`: port 0 is not a usable UDP port"));
                }
                Ok(Self::Udp {
                    host: host.to_string(),
                    port,
                })
            }
            "radio" => {
                let parts: Vec<&str> = rest.split('?').next().unwrap_or("").split('/').collect();
                if parts.len() < 3 || parts[0].parse::<u8>().is_err() {
                    return Err(format!(
                        "`{text}`: expected radio://DONGLE/CHANNEL/RATE[/ADDRESS], e.g. radio://0/80/2M/E7E7E7E7E7"
                    ));
                }
                match parts[1].parse::<u8>() {
                    Ok(ch) if ch <= 125 => {}
                    _ => {
                        return Err(format!(
                            "`{text}`: radio channel `{}` must be 0–125",
                            parts[1]
                        ));
                    }
                }
                if let Some(addr) = parts
                    .get(3)
                    .filter(|a| a.len() != 10 || !a.chars().all(|c| c.is_ascii_hexdigit()))
                {
                    return Err(format!(
                        "`{text}`: radio address `{addr}` must be 10 hex digits (e.g. E7E7E7E7E7)"
                    ));
                }
                Ok(Self::Radio(text.to_string()))
            }
            "usb" => {
                if rest.is_empty() {
                    return Err(format!("`{text}`: expected usb://INDEX or usb://SERIAL"));
                }
                Ok(Self::Usb(text.to_string()))
            }
            other => Err(format!(
                "`{text}`: unknown scheme `{other}`; expected sim, udp, radio or usb"
            )),
        }
    }

    /// True for links that reach in-process virtual Crazyflies.
    pub fn is_sim(&self) -> bool {
        matches!(self, Self::Sim { .. })
    }
}

impl fmt::Display for LinkUri {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Sim { name, radio: 0 } => write!(f, "sim://{name}"),
            Self::Sim { name, radio } => write!(f, "sim://{name}?radio={radio}"),
            Self::Udp { host, port } => write!(f, "udp://{host}:{port}"),
            Self::Radio(s) | Self::Usb(s) => f.write_str(s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_each_scheme() {
        assert_eq!(
            LinkUri::parse("sim://cf1").unwrap(),
            LinkUri::Sim {
                name: "cf1".into(),
                radio: 0
            }
        );
        let on_1 = LinkUri::parse("sim://cf4?radio=1").unwrap();
        assert_eq!(
            on_1,
            LinkUri::Sim {
                name: "cf4".into(),
                radio: 1
            }
        );
        assert_eq!(on_1.to_string(), "sim://cf4?radio=1");
        assert!(LinkUri::parse("sim://cf4?radio=x").is_err());
        assert!(LinkUri::parse("sim://cf4?channel=3").is_err());
        assert_eq!(
            LinkUri::parse("udp://127.0.0.1:19850").unwrap(),
            LinkUri::Udp {
                host: "127.0.0.1".into(),
                port: 19850
            }
        );
        assert!(matches!(
            LinkUri::parse("radio://0/80/2M/E7E7E7E7E7").unwrap(),
            LinkUri::Radio(_)
        ));
        assert!(matches!(
            LinkUri::parse("usb://0").unwrap(),
            LinkUri::Usb(_)
        ));
    }

    #[test]
    fn rejects_bad_uris_with_reasons() {
        assert!(
            LinkUri::parse("cf1")
                .unwrap_err()
                .contains("not a link URI")
        );
        assert!(
            LinkUri::parse("udp://host")
                .unwrap_err()
                .contains("HOST:PORT")
        );
        assert!(
            LinkUri::parse("udp://h:99999")
                .unwrap_err()
                .contains("not a UDP port")
        );
        assert!(
            LinkUri::parse("radio://0/200/2M")
                .unwrap_err()
                .contains("0–125")
        );
        assert!(
            LinkUri::parse("radio://0/80/2M/XYZ")
                .unwrap_err()
                .contains("10 hex")
        );
        assert!(
            LinkUri::parse("tcp://x:1")
                .unwrap_err()
                .contains("unknown scheme")
        );
        assert!(LinkUri::parse("sim://a b").unwrap_err().contains("letters"));
    }
}
