import Foundation

/// Where the bundled default model lives in the package's resource bundle.
enum DefaultModelResources {
    static var folder: URL {
        (Bundle.module.resourceURL ?? Bundle.module.bundleURL).appendingPathComponent("DefaultModel", isDirectory: true)
    }

    static var weights: URL { folder.appendingPathComponent("weights.json") }
}
