//! Curvature angles of a coronal path (the spinous-process angle method).
