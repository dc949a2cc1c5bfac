//! What crosses between the two PCs of a stack on two hosts (`net_gateway`'s processes carry
//! it on Zenoh): [`envelope`], a perception query with the one frame it names and the answer,
//! and their checks; [`answered`], the answers kept so that a query sent again is never put to
//! perception twice. Pure: no network, no clock (the times are passed in).

pub mod answered;
pub mod envelope;
