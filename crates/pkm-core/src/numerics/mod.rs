//! Small numerical building blocks shared by the models: quadrature, root finding and
//! the generalized symmetric eigenproblem.

pub mod eigen;
pub mod quadrature;
pub mod roots;
