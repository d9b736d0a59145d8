//! `serve --audit-keep-days`: every hour, the audit entries from before midnight (UTC) of the
//! day that many days ago go to a file of their own in the archive directory (`db::archive`).
//! Several nodes may do it at once: their archives are serialised by the database, and the
//! later ones find nothing left to move.

use super::Ctx;
use crate::db;
use std::time::Duration;

/// How often the sweep looks for entries past their keep.
pub(super) const SWEEP_EVERY: Duration = Duration::from_secs(3600);

pub(super) async fn sweep(ctx: &Ctx) {
    let Some(keep) = &ctx.audit else { return };
    let before = match db::archive::days_ago(&ctx.pool, keep.keep_days).await {
        Ok(day) => day,
        Err(e) => {
            let fault = db::fault(&e);
            tracing::error!(error = %e, ?fault, "the audit retention sweep failed");
            return;
        }
    };
    let file = db::archive::sweep_file(&keep.dir, &before);
    let by = db::archive::Archivist {
        actor: "(server)".into(),
        path: format!("kincal serve --audit-keep-days {}", keep.keep_days),
        remote: "server".into(),
    };
    match db::archive::archive(&ctx.pool, &before, &file, &by).await {
        Ok(None) => {}
        Ok(Some(a)) => tracing::info!(entries = a.entries, before = %before,
            file = %a.file.display(), "archived audit entries past --audit-keep-days"),
        Err(e) => tracing::error!(error = %e, "archiving the audit log failed"),
    }
}
