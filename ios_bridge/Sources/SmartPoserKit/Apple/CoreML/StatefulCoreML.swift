import Foundation
#if canImport(CoreML)
import CoreML
#endif

/// `StatefulCoreMLSupport` on the platforms that have `MLState`.
@available(iOS 18.0, macOS 15.0, watchOS 11.0, tvOS 18.0, *)
struct StatefulCoreML: StatefulCoreMLSupport {
    func isStateful(_ model: MLModel) -> Bool { !model.modelDescription.stateDescriptionsByName.isEmpty }

    func makeState(_ model: MLModel) -> AnyObject { model.makeState() }

    func prediction(_ model: MLModel, from input: MLFeatureProvider, using state: AnyObject) throws -> MLFeatureProvider {
        guard let s = state as? MLState else { throw SmartPoserError.modelMismatch("the stateful model's state is not an MLState") }
        return try model.prediction(from: input, using: s)
    }
}
