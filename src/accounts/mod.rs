//! Accounts: roles, who is asking, and API tokens (issued once, stored only as a hash).

use rand::RngCore;
use sha2::{Digest, Sha256};
use std::fmt;
use std::str::FromStr;

/// What an account may do; each role may do everything the ones before it may.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Reads everything.
    Viewer,
    /// Also uploads datasets, submits jobs, and cancels or deletes its own.
    Operator,
    /// Also manages robots, users and everyone's work, and reads the audit log.
    Admin,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Viewer, Role::Operator, Role::Admin];

    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Operator => "operator",
            Role::Admin => "admin",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Role {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "viewer" => Ok(Role::Viewer),
            "operator" => Ok(Role::Operator),
            "admin" => Ok(Role::Admin),
            _ => Err(format!(
                "unknown role '{}'; use viewer, operator or admin",
                s.trim()
            )),
        }
    }
}

/// Who made a request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Identity {
    /// Accounts are off (no account and no `--token`): anyone who reaches the port may do
    /// everything, and nothing is owned.
    Open,
    /// The bootstrap `--token`: an admin named [`BOOTSTRAP`].
    Bootstrap,
    /// A user account.
    User { name: String, role: Role },
}

/// The owner and actor name recorded for the bootstrap `--token` (not a valid account name).
pub const BOOTSTRAP: &str = "(token)";

impl Identity {
    pub fn role(&self) -> Role {
        match self {
            Identity::Open | Identity::Bootstrap => Role::Admin,
            Identity::User { role, .. } => *role,
        }
    }

    /// The name recorded as owner and in the audit log (none when accounts are off).
    pub fn name(&self) -> Option<&str> {
        match self {
            Identity::Open => None,
            Identity::Bootstrap => Some(BOOTSTRAP),
            Identity::User { name, .. } => Some(name),
        }
    }

    /// May this caller cancel or delete something `owner` created? Admins (and everyone when
    /// accounts are off) may touch everything; an operator only its own.
    pub fn may_change(&self, owner: Option<&str>) -> bool {
        match self {
            Identity::Open | Identity::Bootstrap => true,
            Identity::User { role, .. } if *role == Role::Admin => true,
            Identity::User { name, role } => {
                *role >= Role::Operator && owner.is_some_and(|o| o.eq_ignore_ascii_case(name))
            }
        }
    }
}

/// The prefix of every issued token, so one found in a log or a paste is recognisable.
pub const TOKEN_PREFIX: &str = "kct_";

/// A new API token: 256 bits from the operating system's generator, hex-encoded.
pub fn new_token() -> String {
    let mut bytes = [0u8; 32];
    rand::rngs::OsRng.fill_bytes(&mut bytes);
    let mut s = String::with_capacity(TOKEN_PREFIX.len() + 64);
    s.push_str(TOKEN_PREFIX);
    for b in bytes {
        s.push_str(&format!("{b:02x}"));
    }
    s
}

/// What is stored of a token: its SHA-256.
pub fn token_hash(token: &str) -> [u8; 32] {
    Sha256::digest(token.as_bytes()).into()
}

/// Account names: 1 to 64 letters, digits, `.`, `_`, `-` or `@`, starting with a letter or digit.
pub fn check_name(name: &str) -> Result<&str, NameError> {
    let name = name.trim();
    let ok_char = |c: char| c.is_ascii_alphanumeric() || "._-@".contains(c);
    if name.is_empty() || name.len() > 64 {
        return Err(NameError::Length);
    }
    if !name.starts_with(|c: char| c.is_ascii_alphanumeric()) || !name.chars().all(ok_char) {
        return Err(NameError::Characters(name.to_owned()));
    }
    Ok(name)
}

/// A refused user name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NameError {
    #[error("a user name has 1 to 64 characters")]
    Length,
    #[error(
        "invalid user name '{0}': use letters, digits, '.', '_', '-' or '@', starting with a \
         letter or digit"
    )]
    Characters(String),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_long_random_and_hashed() {
        let a = new_token();
        let b = new_token();
        assert_ne!(a, b);
        assert!(a.starts_with(TOKEN_PREFIX));
        assert_eq!(a.len(), TOKEN_PREFIX.len() + 64, "256 bits in hex");
        assert!(
            a[TOKEN_PREFIX.len()..]
                .chars()
                .all(|c| c.is_ascii_hexdigit())
        );
        assert_eq!(token_hash(&a), token_hash(&a));
        assert_ne!(token_hash(&a), token_hash(&b));
    }

    #[test]
    fn roles_order_and_ownership() {
        assert!(Role::Viewer < Role::Operator && Role::Operator < Role::Admin);
        let op = Identity::User {
            name: "ana".into(),
            role: Role::Operator,
        };
        assert!(op.may_change(Some("ANA")));
        assert!(!op.may_change(Some("bo")));
        assert!(
            !op.may_change(None),
            "an operator may not change unowned work"
        );
        let viewer = Identity::User {
            name: "ana".into(),
            role: Role::Viewer,
        };
        assert!(!viewer.may_change(Some("ana")));
        assert!(Identity::Open.may_change(None));
        assert!(Identity::Bootstrap.may_change(Some("bo")));
    }

    #[test]
    fn names_and_roles_parse() {
        assert_eq!(check_name(" ana.b@plant-2 "), Ok("ana.b@plant-2"));
        assert!(check_name("(token)").is_err());
        assert!(check_name("").is_err());
        assert!(check_name("a b").is_err());
        assert_eq!("Operator".parse::<Role>(), Ok(Role::Operator));
        assert!("root".parse::<Role>().unwrap_err().contains("viewer"));
    }
}
