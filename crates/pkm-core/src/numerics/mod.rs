//! Small numerical building blocks shared by the models: quadrature, root finding, the
//! generalized symmetric eigenproblem and the matrix–vector kernels of the linearised
//! method.

pub mod dense;
pub mod eigen;
pub mod quadrature;
pub mod roots;
