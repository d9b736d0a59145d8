//! Schemas of query parameters whose values the server checks beyond "a string": a checker
//! that generates from the schema then only sends values the server takes.

use utoipa::openapi::schema::{
    AnyOfBuilder, KnownFormat, ObjectBuilder, Schema, SchemaFormat, Type,
};

fn string() -> ObjectBuilder {
    ObjectBuilder::new().schema_type(Type::String)
}

fn words(words: &[&str]) -> Schema {
    string().enum_values(Some(words.iter().copied())).into()
}

/// `cursor` of the lists of datasets and jobs: the last public id (a UUID) of a page.
pub fn uuid_cursor() -> Schema {
    string()
        .format(Some(SchemaFormat::KnownFormat(KnownFormat::Uuid)))
        .pattern(Some(super::rules::UUID))
        .description(Some("The `next-cursor` header of the previous page."))
        .into()
}

/// `cursor` of the audit log: the last entry id of a page.
pub fn id_cursor() -> Schema {
    string()
        .pattern(Some("^[0-9]{1,18}$"))
        .description(Some("The `next-cursor` header of the previous page."))
        .into()
}

/// `cursor` of the robot list: the last name of a page, hex-encoded.
pub fn hex_cursor() -> Schema {
    string()
        .pattern(Some("^([0-9a-f]{2}){1,256}$"))
        .description(Some("The `next-cursor` header of the previous page."))
        .into()
}

/// `since` and `until` of the audit log: a date or an RFC 3339 date-time.
pub fn time_filter() -> Schema {
    AnyOfBuilder::new()
        .item(string().format(Some(SchemaFormat::KnownFormat(KnownFormat::Date))))
        .item(string().format(Some(SchemaFormat::KnownFormat(KnownFormat::DateTime))))
        .description(Some(
            "A date (`2026-12-13`) or an RFC 3339 time (`2026-12-13T08:00:00Z`, \
             `2026-12-13T09:00:00+01:00`).",
        ))
        .into()
}

/// `outcome` of the audit log.
pub fn outcome() -> Schema {
    words(&crate::db::audit::OUTCOMES)
}

/// `length_unit` of an upload.
pub fn length_unit() -> Schema {
    words(crate::dataset::LengthUnit::WORDS)
}

/// `angle_unit` of an upload.
pub fn angle_unit() -> Schema {
    words(crate::dataset::AngleUnit::WORDS)
}

/// `delimiter` of an upload.
pub fn delimiter() -> Schema {
    words(crate::dataset::Delimiter::WORDS)
}
