//! The layers around the routes: who may do what and the audit (`access`), the limit on failed
//! authentication (`auth_limit`), each client's share of the connections (`peers`), and the browser protections (`protect`).

pub mod access;
pub mod auth_limit;
pub mod peers;
pub mod protect;
