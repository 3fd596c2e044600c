import Foundation
#if canImport(CoreML)
import CoreML
#endif

/// The part of Core ML that only iOS 18 / macOS 15 / watchOS 11 / tvOS 18 have (`MLState`), behind an
/// interface without availability annotations: `Availability.statefulCoreML` hands out the one
/// implementation after the package's single `#available` check.
protocol StatefulCoreMLSupport {
    /// True when the model declares states (the stateful `SmartPoserStreaming` export).
    func isStateful(_ model: MLModel) -> Bool
    /// A fresh, zero-filled state of the model (an `MLState`).
    func makeState(_ model: MLModel) -> AnyObject
    /// One prediction that reads and updates `state` (an `MLState` made by `makeState`).
    func prediction(_ model: MLModel, from input: MLFeatureProvider, using state: AnyObject) throws -> MLFeatureProvider
}
