pub mod control;
pub mod description;
pub mod plant;
pub mod trajectory;
